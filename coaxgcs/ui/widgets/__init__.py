"""Widgets that render parts of a :class:`coaxgcs.console.state.Snapshot`."""
