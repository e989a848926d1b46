"""The MAVLink link: codec (the only pymavlink importer), sans-IO protocol, transports."""
