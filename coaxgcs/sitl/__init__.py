"""The SITL: a MAVLink vehicle around a simulated coaxial airframe and the on-board ESO+MPC.

Layers, from the inside out:

- :mod:`.plant` physics (RK4 at a fixed step), actuators, PWM mapping and sensors;
- :mod:`.disturbance` the external disturbance models, fast scalar code for the physics loop;
- :mod:`.params` the typed parameter table and the controller built from it;
- :mod:`.vehicle` the vehicle-side protocol, sans-IO: decoded messages and simulated time in,
  messages to send out;
- :mod:`.links` and :mod:`.server` the sockets, the pseudo-terminal and the clock;
- :mod:`.launcher` runs a SITL as a subprocess for tests, demos and the TUI.
"""
