"""Calibration of the twin from rig and field logs, after the paper's Section 3 (numpy/scipy on the core's laws).

Split along its seams; every name is importable from here as before:

* :mod:`.conditioning`: check, align, window and sign-condition one log, unit-slip checks,
  bit-speed statistics and the spectral stick-slip period;
* :mod:`.bitrock_fit`: the bit-rock law fit (Eq. 19 binning; Eq. 5, Stribeck or linear law by a
  seeded global search; AIC/BIC comparison; honest-fit checks);
* :mod:`.ou_fit`: the coupled-process fit (Eq. 20-32, exact-discretisation OU estimate,
  decimation and autocorrelation checks);
* :mod:`.identify`: the rig's string (stiffness, inertias, damping) from its logs;
* :mod:`.pipeline`: both steps, plausibility warnings, :class:`CalibrationResult`;
* :mod:`.validation`: the calibrated twin of the user's rig simulated next to the logs;
* :mod:`.report`: ``calibrate --report``'s figures and summary (matplotlib; not imported here);
* :mod:`.text`: quantities in words, in the unit their scale suits.

All inputs are SI: time [s], bit speed [rad/s], torque [N m], WOB [N]. Every failure a
user's data can cause raises :class:`~drill_twin.errors.CalibrationError` with a message
that says what was found.
"""

from __future__ import annotations

from .conditioning import (MIN_SAMPLES, STICK_FRACTION, LogData, NanPolicy, Sign, align_to, apply_sign,
                           bit_speed_stats, log_severity, parse_window, prepare_log,
                           stick_slip_period_s, sticks)
from .bitrock_fit import (EQ19_BOUNDS, LEVEL_COEFFS, MAX_RMS, BinnedCurve, DeterministicFit, LawFit, bin_tob,
                          fit_bitrock, fit_law, scale_level, select_law)
from .ou_fit import OUCheck, OUEstimate, StochasticFit, acf, fit_stochastic, ou_mle, torque_ratio
from .pipeline import MU_RANGE, RPM_RANGE, CalibrationResult, calibrate
from .text import fmt_force, fmt_torque
from .validation import TOLERANCES, ValidationRun, compare_stats, validation_runs

__all__ = [
    "EQ19_BOUNDS", "LEVEL_COEFFS", "MAX_RMS", "MIN_SAMPLES", "STICK_FRACTION", "MU_RANGE", "RPM_RANGE", "TOLERANCES",
    "NanPolicy", "Sign", "LogData", "BinnedCurve", "LawFit", "DeterministicFit", "OUEstimate", "OUCheck",
    "StochasticFit", "CalibrationResult", "ValidationRun",
    "prepare_log", "align_to", "apply_sign", "parse_window", "log_severity", "sticks", "bit_speed_stats",
    "stick_slip_period_s", "fmt_force", "fmt_torque", "bin_tob", "fit_law", "fit_bitrock", "select_law",
    "scale_level", "torque_ratio", "ou_mle", "acf", "fit_stochastic", "calibrate", "compare_stats",
    "validation_runs",
]
