"""PX4 SITL on the plant: the physics (physics) and sensors (sensors) behind the TCP server
simulator_mavlink connects to (simulator), its start, stop and airframe (sitl,
22100_acv_hovercraft). A sibling of hil.ardupilot, which it never imports."""
