"""`acv hil`: the controller flying a vehicle over MAVLink. The bridge (bridge) checks the vehicle
before it arms (preflight), runs the fixed-rate loop (loop), sends thrust and rudder as the
autopilot takes them (actuator_messages) and stops safely however the run ends (safe_stop);
`acv replay --send` sends a log's commands again (replay_send). Imports hil.mavlink and hil.craft."""
