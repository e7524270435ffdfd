"""Everything that speaks to an autopilot, in rooms (docs/architecture.md): mavlink and craft at
the bottom, the bridge (`acv hil`) on them, the simulated vehicle (`acv vehicle`), the SITL flight
routine (sitl), and the autopilots that implement it (ardupilot, px4), siblings at the top."""
