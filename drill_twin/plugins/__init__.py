"""Example plug-in controller laws (see :mod:`drill_twin.core.plugin`)."""
