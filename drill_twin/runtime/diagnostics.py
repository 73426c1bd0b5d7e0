"""The plant's ``/diagnostics`` policy, free of ROS: when a status is due and what level it has.

Levels are the byte values of ``diagnostic_msgs/DiagnosticStatus`` (OK 0, WARN 1, ERROR 2), so
the node passes them through. First match wins:

- ERROR ``fault: ...``: a fault (a blow-up, a refused start);
- ERROR the conflict's text: more than one command publisher;
- WARN ``handed over to the internal speed loop: ...``: real time, late or rejected commands
  or a growing speed error handed over;
- WARN ``fallback '...': controller silent``: the watchdog tripped;
- WARN ``DMM stream jitter p99 above 2 ms``: real time only (wall-clock periods mean nothing in
  lock-step);
- OK ``running``.

A status is due every ``diagnostics_period_s`` of sim time (:meth:`PlantDiagnostics.due`, at
state k > 0) and, at the host's call, on every watchdog trip, resume, hand-over, conflict and
fault. ``test/test_runtime_diagnostics.py`` covers it without DDS.
"""

from __future__ import annotations

__all__ = ["OK", "WARN", "ERROR", "JITTER_WARN_MS", "PlantDiagnostics", "plant_level"]

OK, WARN, ERROR = 0, 1, 2
JITTER_WARN_MS = 2.0  # real time: DMM jitter p99 above this is a WARN


def plant_level(*, fault: str | None, conflict: str | None, degraded: str | None, fallback_active: bool,
                fallback: str, realtime: bool, dmm_jitter_p99_ms: float) -> tuple[int, str]:
    """(level, message) of the plant's status."""
    if fault:
        return ERROR, f"fault: {fault}"
    if conflict:
        return ERROR, conflict
    if degraded is not None:
        return WARN, f"handed over to the internal speed loop: {degraded}"
    if fallback_active:
        return WARN, f"fallback '{fallback}': controller silent"
    if realtime and dmm_jitter_p99_ms > JITTER_WARN_MS:
        return WARN, f"DMM stream jitter p99 above {JITTER_WARN_MS:g} ms"
    return OK, "running"


class PlantDiagnostics:
    """The periodic status: every ``diagnostics_period_s`` [sim] at a control period of ``period_s``."""

    def __init__(self, period_s: float, diagnostics_period_s: float, realtime: bool) -> None:
        self.every = max(1, int(round(diagnostics_period_s / period_s)))
        self.realtime = realtime

    def due(self, k: int) -> bool:
        """State ``k`` is published with a status (never state 0)."""
        return bool(k) and k % self.every == 0

    def level(self, report: dict) -> tuple[int, str]:
        """(level, message) from the plant's report (its ``fault``, ``conflict``, ``degraded``,
        ``fallback_active``, ``fallback`` and ``dmm_jitter_p99_ms``)."""
        return plant_level(fault=report["fault"], conflict=report["conflict"], degraded=report["degraded"],
                           fallback_active=report["fallback_active"], fallback=report["fallback"],
                           realtime=self.realtime, dmm_jitter_p99_ms=report["dmm_jitter_p99_ms"])
