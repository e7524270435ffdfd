"""What every autopilot's SITL flight needs: the one flight routine and the interface an autopilot
implements for it (flight), the private network namespace (netns) and the forwarding into it
(netns_forward), the link emulator, the physics watch, the flags shared with the physics process
and the parent-death signal. Imports hil.bridge, hil.mavlink and hil.craft, never an autopilot."""
