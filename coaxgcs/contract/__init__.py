"""The vehicle contract: what each autopilot (this project's SITL, ArduPilot, PX4) is told and
tells, as data the SITL and the ground station share (``profiles``: modes, arming, setpoints,
safe state, parameter exclusions, failsafe parameters, the roll servo)."""
