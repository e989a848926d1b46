"""The MAVLink link: sans-IO protocol, transports, the runner (codec, samples and events are in
:mod:`coaxgcs.wire`)."""
