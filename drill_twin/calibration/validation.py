"""Validation: the calibrated twin of the user's rig simulated at each log's operating point.

The twin is built from the same flat parameters the output file holds (the user's string
or rig file, the fitted law, the coupled process), so what is validated is what ``up``,
``simulate`` and ``severity-map`` will run. Log and twin are compared on severity, the
stick-slip period (spectral peak), bit-speed mean and std and the fraction of time stuck,
each with a stated tolerance, and a verdict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import BlowUpError, CalibrationError
from .conditioning import LogData, bit_speed_stats

__all__ = ["TOLERANCES", "ValidationRun", "validation_runs", "compare_stats"]

FloatArray = NDArray[np.float64]

#: key -> (label, kind, tolerance): 'rel' relative to the log's value, 'abs' absolute,
#: 'omega' relative to the nominal speed. Chosen to separate "the same regime and cycle"
#: from "another regime": a calibrated twin of the right rig lands well inside them, the
#: field string run against a lab log misses several by orders of magnitude.
TOLERANCES: dict[str, tuple[str, str, float]] = {
    "severity": ("severity [-]", "abs", 0.25),
    "period_s": ("stick-slip period (spectral peak) [s]", "rel", 0.25),
    "mean_rpm": ("bit speed mean [rpm]", "omega", 0.10),
    "std_rpm": ("bit speed std [rpm]", "rel", 0.35),
    "stick_fraction": ("time stuck (< 0.1 Omega) [-]", "abs", 0.10),
}


def compare_stats(log: Mapping[str, float], twin: Mapping[str, float], rpm: float,
                  stick_slip: bool = True, twin_std: Mapping[str, float] | None = None,
                  ) -> list[tuple[str, str, float, float, str, bool | None]]:
    """Rows (key, label, log, twin, tolerance text, within?) for :data:`TOLERANCES`;
    ``within`` is None where a row does not apply (no period without stick-slip).

    ``twin_std``: the spread of each statistic over the twin's realizations. A log is ONE
    realization of its rig, so a stochastic twin's statistic is allowed that scatter on top of
    the tolerance (the limit grows by 2 standard deviations; the text says so).
    """
    rows = []
    for key, (label, kind, tol) in TOLERANCES.items():
        a, b = float(log.get(key, math.nan)), float(twin.get(key, math.nan))
        if key == "period_s" and not stick_slip:
            rows.append((key, label, a, b, "n/a (no stick-slip)", None))
            continue
        if kind == "rel":
            lim, text = tol * abs(a), f"+-{100 * tol:.0f} %"
        elif kind == "omega":
            lim, text = tol * rpm, f"+-{100 * tol:.0f} % of Omega"
        else:
            lim, text = tol, f"+-{tol:g}"
        sd = float((twin_std or {}).get(key, 0.0))
        if math.isfinite(sd) and sd > 0.0:
            lim += 2.0 * sd
            text += " + 2 sd"
        ok = bool(math.isfinite(a) and math.isfinite(b) and abs(a - b) <= lim)
        rows.append((key, label, a, b, text, ok))
    return rows


@dataclass(frozen=True)
class ValidationRun:
    """The calibrated twin simulated at one log's operating point, next to the log.

    ``twin_stats`` are the means over ``realizations`` seeded runs (one realization's
    bit-speed spread scatters by tens of percent), ``twin_stats_std`` their spread;
    ``rows`` the comparison (:func:`compare_stats`) and ``verdict`` True when every row
    that applies is within its tolerance; ``string_file`` the string the twin ran
    ('' = the packaged field string).
    """

    name: str
    rpm: float
    wob_kn: float
    duration_s: float
    realizations: int
    log_stats: dict[str, float]
    twin_stats: dict[str, float]
    twin_stats_std: dict[str, float]
    t_s: FloatArray  # the twin's sample times [s]
    w_bit_rad_s: FloatArray  # the twin's bit speed [rad/s], shape (realizations, samples)
    rows: tuple[tuple[str, str, float, float, str, bool | None], ...] = ()
    verdict: bool = True
    string_file: str = ""
    stick_slip: bool = True

    @property
    def failed(self) -> tuple[str, ...]:
        return tuple(r[1] for r in self.rows if r[5] is False)


def validation_runs(result: Any, base_params: Mapping[str, object] | None = None, *,
                    which: tuple[str, ...] = ("stick_slip", "steady"), duration_s: float | None = None,
                    seed: int = 0, realizations: int = 3) -> tuple[ValidationRun, ...]:
    """Simulate the calibrated twin at each log's nominal speed and mean WOB with the
    paper's continuous controller, sampled at the log's rate, as long as the log (or
    ``duration_s``): one deterministic spin-up run, then ``realizations`` stochastic runs
    from its end state (the paper's start) with seeds ``seed, seed + 1, ...`` (one run
    when the calibration is deterministic). ``base_params`` are the twin's flat parameters
    (the user's string, inertia, gains); the calibrated ones are laid over them."""
    from ..config import twin_config
    from ..core.simulate import simulate

    if realizations < 1:
        raise CalibrationError(f"need at least one validation realization, got {realizations}")
    out = []
    for key in which:
        log: LogData | None = getattr(result, key)
        if log is None:
            continue
        params = dict(base_params or {})
        params.update({k: v for k, v in result.to_params().items() if not k.startswith("calibration.")})
        params.update({"set_speed_rpm": result.rpm, "wob_kn": log.wob_n / 1e3})
        try:
            cfg = twin_config(params, continuous=True)
        except Exception as err:
            raise CalibrationError(f"cannot build the twin to validate against: {err}") from err
        dur = float(duration_s if duration_s is not None else log.duration_s)
        dt_rec = max(cfg.dt_s, round(log.dt_s / cfg.dt_s) * cfg.dt_s)
        n_real = realizations if cfg.stochastic is not None else 1
        try:
            x0 = simulate(replace(cfg, stochastic=None), dur, start="spinup", record_period_s=dt_rec).x_final
            sims = [simulate(cfg, dur, x0=x0, seed=seed + k, record_period_s=dt_rec) for k in range(n_real)]
        except BlowUpError as err:
            raise CalibrationError(
                f"the calibrated twin blew up at {log.name}'s operating point ({err}); at lab scale the step dt_s "
                "must resolve the law's slope at rest (Wob R mu_s / sign_eps_rad_s) and the controller: lower dt_s "
                "in the rig file, or pass --accept without --validate") from None
        stats = [bit_speed_stats(sm.w_bit, result.omega_rad_s, dt_rec) for sm in sims]
        log_stats = bit_speed_stats(log.bit_speed_rad_s, result.omega_rad_s, log.dt_s)
        twin_mean = {k: float(np.mean([st[k] for st in stats])) for k in stats[0]}
        ss = key == "stick_slip"
        twin_std = {k: float(np.std([st[k] for st in stats])) for k in stats[0]}
        rows = tuple(compare_stats(log_stats, twin_mean, result.rpm, stick_slip=ss, twin_std=twin_std))
        out.append(ValidationRun(
            name=log.name, rpm=result.rpm, wob_kn=log.wob_n / 1e3, duration_s=dur, realizations=n_real,
            log_stats=log_stats, twin_stats=twin_mean, twin_stats_std=twin_std,
            t_s=sims[0].t, w_bit_rad_s=np.stack([sm.w_bit for sm in sims]), rows=rows,
            verdict=all(r[5] is not False for r in rows), string_file=str(params.get("string_config_file", "") or ""),
            stick_slip=ss))
    return tuple(out)
