"""ArduPilot Rover SITL on the plant: its JSON physics backend (json_physics), its start, stop
and parameters (sitl, hovercraft.parm). A sibling of hil.px4, which it never imports."""
