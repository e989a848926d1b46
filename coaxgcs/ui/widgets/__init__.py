"""Widgets that render parts of a :class:`coaxgcs.ui.state.Snapshot`."""
