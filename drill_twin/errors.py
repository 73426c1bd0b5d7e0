"""One exception hierarchy for the whole project.

Every error a user can cause derives from :class:`DrillTwinError`; CLIs catch it in one
place and print ``error: <message>`` (exit 2). Third-party errors are translated with
``raise XError(...) from err``.
"""

__all__ = [
    "DrillTwinError",
    "ConfigError",
    "SimulationError",
    "BlowUpError",
    "BagError",
    "CalibrationError",
    "SchedulingError",
]


class DrillTwinError(Exception):
    """Base class of every drill_twin error."""


class ConfigError(DrillTwinError, ValueError):
    """A configuration value, parameter or CLI argument is invalid."""


class SimulationError(DrillTwinError):
    """The simulation could not proceed."""


class BlowUpError(SimulationError):
    """The state became non-finite (numerical blow-up)."""


class BagError(DrillTwinError):
    """A bag could not be read or written."""


class CalibrationError(DrillTwinError):
    """Calibration from logs failed (bad data, no convergence...)."""


class SchedulingError(DrillTwinError):
    """A scheduling policy (SCHED_FIFO for the real-time loop) is not permitted on this machine."""
