"""What the tests share besides conftest.py: the real autopilots' harness (sitl_harness), ground
stations and relays run as processes (sitl_gcs, px4_gcs, mavlink_proxy, pty_relay, sitl_sender,
stuck_viewer), an HTTP server of byte ranges (range_server), and eq. (3) solved by SciPy
(plant_reference), the independent reference the plant is checked against."""
