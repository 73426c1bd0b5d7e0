"""Identify a rig's torsional string from its logs: stiffness, bit-end inertia, damping (and top inertia).

The bit end of a string in its first torsional mode obeys (model notes, section 10)

    J dw_b/dt = k (theta_t - theta_b) + c (w_t - w_b) - TOB,

the twist ``theta_t - theta_b`` being the integral of the two logged speeds' difference plus
an unknown offset. Two fits, compared:

* **Equation error** (:func:`equation_error_fit`): every column (bit acceleration, twist,
  speed difference, TOB) goes through the *same* zero-phase low-pass (a linear filter commutes
  with the linear equation, so the equation holds for the filtered signals exactly, and the
  filter's phase cancels), then ordinary least squares of ``dw_b/dt`` on (twist, speed
  difference, TOB, 1, t): the constant is the twist offset, the trend a relative offset or gain
  error of the two speed sensors. Noise is cut by the low-pass before it reaches the
  regressors; its uncertainty is a delete-one-block jackknife (the filtered residuals are
  correlated, so the textbook OLS sigma would be far too small).
* **Output error** (:func:`output_error_fit`): the identified twin (a two-node chain: top
  inertia, shaft, bit inertia, with the calibrated bit-rock law) is *simulated* by the project's
  one compiled step with node 0 driven along the logged top speed
  (:mod:`~drill_twin.core.replay`), over segments of the log run side by side as lanes, each
  started from the log's state; k, J, c are fitted so that the simulated bit speed *and* TOB
  match the logged ones (each over its std, all through the same low-pass): the bit speed alone
  fixes only k / J, c / J and the law / J (scaling all four leaves the motion unchanged), the
  TOB pins the scale. Sensor noise enters only the compared outputs, so it does not bias the
  fit; what the law gets wrong does.

The twin gets the equation-error k, J (no law enters them) and c (the output error's where the
equation error's comes out negative); the output error checks them.

With the top torque logged, the top inertia follows from the top end,
``Ir dw_t/dt = T_top - Ts`` with the shaft torque ``Ts = J dw_b/dt + TOB`` from the bit end
(:func:`top_inertia_fit`, which also fits the bit channels' extra sensor lag).

All inputs SI on one time base: t [s], speeds [rad/s], torques [N m], WOB [N].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import CalibrationError

__all__ = ["EquationErrorFit", "OutputErrorFit", "TopInertiaFit", "StringIdentification", "equation_error_fit",
           "output_error_fit", "top_inertia_fit", "identify_string", "string_yaml", "default_lowpass_hz",
           "twist_estimate", "SHAFT_INERTIA_SHARE"]

FloatArray = NDArray[np.float64]

#: Share of the bit-end inertia carried by the written string's shaft element (the rest is its "bit").
SHAFT_INERTIA_SHARE = 0.01


@dataclass(frozen=True)
class EquationErrorFit:
    """k [N m/rad], J [kg m^2], c [N m s/rad] with 1-sigma (jackknife over ``blocks``), R^2 of the
    bit acceleration; ``offset_rad`` and ``drift_rad_s``: the twist's offset at t[0] and trend;
    ``lowpass_hz`` the filter every column went through."""

    k: float
    J: float
    c: float
    k_std: float
    J_std: float
    c_std: float
    r2: float
    offset_rad: float
    drift_rad_s: float
    lowpass_hz: float
    blocks: int
    n: int

    @property
    def natural_hz(self) -> float:
        """The bit end's frequency against a fixed top, sqrt(k / J) / 2 pi [Hz]."""
        return math.sqrt(self.k / self.J) / (2 * math.pi) if self.k > 0 and self.J > 0 else math.nan


@dataclass(frozen=True)
class OutputErrorFit:
    """k, J, c fitted by simulation (1-sigma from the Jacobian with the residuals' correlation
    counted), R^2 of the bit speed, RMS error [rad/s], ``segments`` x ``segment_s``."""

    k: float
    J: float
    c: float
    k_std: float
    J_std: float
    c_std: float
    r2: float
    rms_rad_s: float
    segments: int
    segment_s: float
    nfev: int
    converged: bool


@dataclass(frozen=True)
class TopInertiaFit:
    """Top inertia [kg m^2] from the top end (needs the top torque), 1-sigma, R^2 of the top torque,
    the fitted relative lag of the bit channels [s]."""

    ir: float
    ir_std: float
    r2: float
    bias_nm: float
    delay_s: float = 0.0  # how much more the bit channels lag than the top channels [s] (fitted)


@dataclass(frozen=True)
class StringIdentification:
    """Both fits and what the twin gets: ``k``, ``J``, ``c`` from the equation-error fit (no law
    enters it), ``c`` from the output error where the equation error's is negative; the output
    error is the check (a warning when they differ by more than 10 %); ``ir`` from
    :class:`TopInertiaFit` or None."""

    ee: EquationErrorFit
    oe: OutputErrorFit | None
    top: TopInertiaFit | None
    k: float
    J: float
    c: float
    source: str
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ir(self) -> float | None:
        return None if self.top is None else self.top.ir

    def to_params(self) -> dict[str, object]:
        """Metadata (``calibration.identify.*``) for the params file."""
        e = self.ee
        out: dict[str, object] = {
            "calibration.identify.source": self.source,
            "calibration.identify.k_nm_rad": self.k, "calibration.identify.j_bit_kg_m2": self.J,
            "calibration.identify.c_nms_rad": self.c,
            "calibration.identify.ee.k_nm_rad": e.k, "calibration.identify.ee.k_std": e.k_std,
            "calibration.identify.ee.j_bit_kg_m2": e.J, "calibration.identify.ee.j_std": e.J_std,
            "calibration.identify.ee.c_nms_rad": e.c, "calibration.identify.ee.c_std": e.c_std,
            "calibration.identify.ee.r2": e.r2, "calibration.identify.ee.lowpass_hz": e.lowpass_hz,
        }
        if self.oe is not None:
            o = self.oe
            out.update({"calibration.identify.oe.k_nm_rad": o.k, "calibration.identify.oe.k_std": o.k_std,
                        "calibration.identify.oe.j_bit_kg_m2": o.J, "calibration.identify.oe.j_std": o.J_std,
                        "calibration.identify.oe.c_nms_rad": o.c, "calibration.identify.oe.c_std": o.c_std,
                        "calibration.identify.oe.r2": o.r2, "calibration.identify.oe.converged": o.converged})
        if self.top is not None:
            out.update({"calibration.identify.top.ir_kg_m2": self.top.ir,
                        "calibration.identify.top.ir_std": self.top.ir_std,
                        "calibration.identify.top.r2": self.top.r2,
                        "calibration.identify.top.delay_s": self.top.delay_s})
        return out


# --------------------------------------------------------------------------- helpers
def _check(t: FloatArray, *cols: FloatArray) -> float:
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 200:
        raise CalibrationError(f"string identification needs at least 200 samples on one time base, got {t.size}")
    for c in cols:
        if np.shape(c) != t.shape:
            raise CalibrationError("string identification: every column must be on the same time base as t")
        if not np.all(np.isfinite(c)):
            raise CalibrationError("string identification: NaN/inf samples (drop them first: --nan skip)")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise CalibrationError("string identification: the time stamps must increase strictly")
    if np.max(dt) > 1.5 * np.min(dt):
        raise CalibrationError("string identification needs evenly sampled signals (give --sample-rate-hz)")
    return float(np.mean(dt))


def _lowpass(x: FloatArray, fc: float, fs: float) -> FloatArray:
    from scipy.signal import butter, sosfiltfilt

    sos = butter(4, fc, fs=fs, output="sos")
    return sosfiltfilt(sos, x, axis=0)


def default_lowpass_hz(w_bit: FloatArray, dt_s: float) -> float:
    """Twice the bit speed's spectral peak (the stick-slip or torsional frequency), at most a
    tenth of the sample rate: wide enough for the dynamics, narrow enough to cut sensor noise
    and the sensors' own (unequal) filters, whose mismatch biases k and J as the band widens."""
    from .conditioning import stick_slip_period_s

    p = stick_slip_period_s(w_bit, dt_s)
    fs = 1.0 / dt_s
    if not (math.isfinite(p) and p > 0):
        return 0.1 * fs
    return float(min(2.0 / p, 0.1 * fs))


def _twist(t: FloatArray, w_top: FloatArray, w_bit: FloatArray) -> FloatArray:
    """Integral of (w_top - w_bit) from t[0] (trapezoid) [rad]."""
    d = np.asarray(w_top, float) - np.asarray(w_bit, float)
    out = np.zeros_like(d)
    out[1:] = np.cumsum(0.5 * (d[1:] + d[:-1]) * np.diff(t))
    return out


def _trim(n: int, fc: float, fs: float) -> slice:
    """Leave out the filter's edge transients (three time constants of the cut-off at either end)."""
    m = int(math.ceil(3.0 * fs / fc))
    if n - 2 * m < 100:
        raise CalibrationError(f"the identification window is too short for its {fc:.3g} Hz low-pass ({n} samples); "
                               "give a longer window or a higher --identify-lowpass-hz")
    return slice(m, n - m)


def _jackknife(X: FloatArray, y: FloatArray, blocks: int) -> tuple[FloatArray, FloatArray]:
    """OLS coefficients and their delete-one-block jackknife covariance."""
    theta = np.linalg.lstsq(X, y, rcond=None)[0]
    edges = np.linspace(0, y.size, blocks + 1).astype(int)
    est = []
    for b in range(blocks):
        keep = np.ones(y.size, bool)
        keep[edges[b]:edges[b + 1]] = False
        est.append(np.linalg.lstsq(X[keep], y[keep], rcond=None)[0])
    e = np.array(est)
    cov = (blocks - 1) / blocks * (e - e.mean(axis=0)).T @ (e - e.mean(axis=0))
    return theta, cov


def _ratio_std(a: float, sa2: float, b: float, sb2: float, sab: float) -> float:
    """1-sigma of a / b by the delta method."""
    g = np.array([1.0 / b, -a / b**2])
    return float(math.sqrt(max(g @ np.array([[sa2, sab], [sab, sb2]]) @ g, 0.0)))


# --------------------------------------------------------------------------- equation error
def equation_error_fit(t_s: FloatArray, w_top: FloatArray, w_bit: FloatArray, tob_nm: FloatArray, *,
                       lowpass_hz: float | None = None, blocks: int = 10) -> EquationErrorFit:
    """The equation-error fit of the bit end (see the module doc)."""
    dt = _check(t_s, w_top, w_bit, tob_nm)
    t = np.asarray(t_s, float) - float(t_s[0])
    fs = 1.0 / dt
    mt, mb = float(np.mean(w_top)), float(np.mean(w_bit))
    if not (mb > 0 and 0.9 < mt / mb < 1.1):
        raise CalibrationError(
            f"the top speed averages {mt * 30 / math.pi:.4g} rpm where the bit averages {mb * 30 / math.pi:.4g} rpm: "
            "over a log the two agree (the twist stays bounded), so the top speed's unit (--top-speed-unit rpm or "
            "rad/s) or sign is wrong, or it is not the same string's")
    fc = default_lowpass_hz(w_bit, dt) if lowpass_hz is None else float(lowpass_hz)
    if not (0 < fc < 0.5 * fs):
        raise CalibrationError(f"identification low-pass {fc:.4g} Hz must be between 0 and half the log's rate "
                               f"({0.5 * fs:.4g} Hz)")
    raw = np.column_stack([np.asarray(w_bit, float), _twist(t, w_top, w_bit),
                           np.asarray(w_top, float) - np.asarray(w_bit, float), np.asarray(tob_nm, float)])
    f = _lowpass(raw, fc, fs)
    acc = np.gradient(f[:, 0], dt)
    keep = _trim(t.size, fc, fs)
    y = acc[keep]
    X = np.column_stack([f[keep, 1], f[keep, 2], f[keep, 3], np.ones(y.size), t[keep]])
    theta, cov = _jackknife(X, y, blocks)
    a_k, a_c, a_T, a_0, a_1 = theta
    if not a_T < 0:
        raise CalibrationError(
            "string identification failed: the bit's acceleration does not fall with the torque on bit (coefficient "
            f"{a_T:.3g}): the TOB or a speed has the wrong sign (--tob-sign, --sign), or the top speed is not the "
            "same string's (--top-speed-topic)")
    J = -1.0 / a_T
    k, c = a_k * J, a_c * J
    if not k > 0:
        raise CalibrationError(f"string identification failed: a negative stiffness ({k:.4g} N m/rad): the top speed's "
                               "unit or sign does not match the bit speed's (--top-speed-unit), or the log does not "
                               "excite the string")
    J_std = abs(J) * math.sqrt(max(cov[2, 2], 0.0)) / abs(a_T)
    # k = -a_k / a_T, c = -a_c / a_T
    k_std = _ratio_std(-a_k, cov[0, 0], a_T, cov[2, 2], -cov[0, 2])
    c_std = _ratio_std(-a_c, cov[1, 1], a_T, cov[2, 2], -cov[1, 2])
    res = y - X @ theta
    r2 = float(1.0 - res @ res / np.sum((y - y.mean()) ** 2))
    return EquationErrorFit(k=float(k), J=float(J), c=float(c), k_std=k_std, J_std=float(J_std), c_std=c_std, r2=r2,
                            offset_rad=float(a_0 / a_k), drift_rad_s=float(a_1 / a_k), lowpass_hz=fc, blocks=blocks,
                            n=int(y.size))


def twist_estimate(t_s: FloatArray, w_top: FloatArray, w_bit: FloatArray, ee: EquationErrorFit) -> FloatArray:
    """The top-to-bit twist [rad] the equation-error fit implies at each sample."""
    t = np.asarray(t_s, float) - float(t_s[0])
    return _twist(t, w_top, w_bit) + ee.offset_rad + ee.drift_rad_s * t


# --------------------------------------------------------------------------- top inertia
def top_inertia_fit(t_s: FloatArray, w_top: FloatArray, w_bit: FloatArray, tob_nm: FloatArray,
                    top_torque_nm: FloatArray, ee: EquationErrorFit, *, blocks: int = 10) -> TopInertiaFit:
    """Ir from ``T_top(t) = Ir dw_t/dt(t) + Ts(t + d) + bias`` on the same filtered columns.

    ``Ts = J dw_b/dt + TOB`` is the torque the shaft carries, from the bit end's own channels and
    the identified J (no twist needed). ``d`` is how much more the bit channels lag than the top
    channels (their sensors' filters differ; a few ms matter against the small ``Ir dw_t/dt``): the
    shift within +-0.1 / low-pass that leaves the least residual (sample grid, then a parabola),
    0 when the least is on the edge of that range.
    """
    dt = _check(t_s, w_top, w_bit, tob_nm, top_torque_nm)
    fs = 1.0 / dt
    fc = ee.lowpass_hz
    mT, ms = float(np.mean(top_torque_nm)), float(np.mean(tob_nm))
    if not (ms > 0 and 0.5 < mT / ms < 5.0):
        raise CalibrationError(
            f"top inertia identification: the top torque averages {mT:.4g} N m where the TOB averages {ms:.4g} N m "
            "(the drive's mean torque is the string's plus the drive's own losses): wrong --top-torque-unit, sign "
            "or topic")
    f = _lowpass(np.column_stack([np.asarray(w_top, float), np.asarray(w_bit, float), np.asarray(tob_nm, float),
                                  np.asarray(top_torque_nm, float)]), fc, fs)
    a_t = np.gradient(f[:, 0], dt)
    ts = ee.J * np.gradient(f[:, 1], dt) + f[:, 2]
    keep = _trim(f.shape[0], fc, fs)
    D = max(1, int(round(0.1 / fc * fs)))
    if keep.start < D + 1:
        keep = slice(D + 1, f.shape[0] - D - 1)
    X = np.column_stack([a_t[keep], np.ones(keep.stop - keep.start)])
    T = f[keep, 3]
    idx = np.arange(keep.start, keep.stop)

    def rss(shift: float) -> float:
        y = T - np.interp(idx + shift, np.arange(ts.size), ts)
        r = y - X @ np.linalg.lstsq(X, y, rcond=None)[0]
        return float(r @ r)

    grid = np.arange(-D, D + 1)
    vals = np.array([rss(float(g)) for g in grid])
    i = int(np.argmin(vals))
    shift = 0.0
    if 0 < i < grid.size - 1:
        a, b, c = vals[i - 1:i + 2]
        den = a - 2 * b + c
        shift = float(grid[i] + (0.5 * (a - c) / den if den > 0 else 0.0))
    y = T - np.interp(idx + shift, np.arange(ts.size), ts)
    theta, cov = _jackknife(X, y, blocks)
    pred = X @ theta + (T - y)
    r2 = float(1.0 - np.sum((T - pred) ** 2) / np.sum((T - T.mean()) ** 2))
    if not theta[0] > 0:
        raise CalibrationError(f"top inertia identification failed ({theta[0]:.4g} kg m^2): the top torque's sign or "
                               "unit does not match (--top-torque-unit), or it is not the drive's torque")
    return TopInertiaFit(ir=float(theta[0]), ir_std=float(math.sqrt(max(cov[0, 0], 0.0))), r2=r2,
                         bias_nm=float(theta[1]), delay_s=shift * dt)


# --------------------------------------------------------------------------- output error
def _two_node(k: float, J: float, c: float, ir: float, r_bit_m: float):  # noqa: ANN202  (StringConfig)
    """The identified chain as a :class:`~drill_twin.config.StringConfig` (see :func:`string_yaml`)."""
    from ..config import Section, StringConfig

    d = string_yaml(k, J, c, r_bit_m)
    s = d["sections"][0]
    b = d["bit"]
    return StringConfig(sections=(Section(s["name"], s["do_m"], s["di_m"], s["length_m"], 1),),
                        bit=Section("bit", b["do_m"], b["di_m"], b["length_m"], 1),
                        shear_modulus_pa=d["shear_modulus_pa"], density_kg_m3=d["density_kg_m3"],
                        bit_radius_m=r_bit_m, rayleigh_alpha_per_s=0.0, rayleigh_beta_s=d["rayleigh_beta_s"],
                        ir_kg_m2=ir)


def output_error_fit(t_s: FloatArray, w_top: FloatArray, w_bit: FloatArray, tob_nm: FloatArray,
                     ee: EquationErrorFit, bitrock, wob_n: float, r_bit_m: float, *,  # noqa: ANN001 (BitRockParams)
                     dt_s: float | None = None, segment_s: float | None = None, max_nfev: int = 60,
                     ) -> OutputErrorFit:
    """Fit k, J, c by simulating the two-node twin driven by the logged top speed (module doc).

    Segments of ``segment_s`` (default: four stick-slip periods, at least 1 s) start from the
    log's state (filtered speeds, the equation-error twist); the law ``bitrock`` at the mean
    ``wob_n`` [N] and radius ``r_bit_m`` [m]; step ``dt_s`` (default: a fiftieth of the fastest
    time scale: dt lambda <= 0.5, a whole fraction of the log's period). Started from the equation-error values.
    """
    from scipy.optimize import least_squares

    from ..core.bitrock import rest_stiffness
    from ..core.replay import replay_lanes, replay_start_state, top_speed_grid
    from ..core.step import compile_model
    from ..core.string import build_model

    dt_log = _check(t_s, w_top, w_bit, tob_nm)
    fs = 1.0 / dt_log
    fc = ee.lowpass_hz
    t = np.asarray(t_s, float) - float(t_s[0])
    f = _lowpass(np.column_stack([np.asarray(w_top, float), np.asarray(w_bit, float), np.asarray(tob_nm, float)]),
                 fc, fs)
    tw = _lowpass(twist_estimate(t_s, w_top, w_bit, ee), fc, fs)
    keep = _trim(t.size, fc, fs)
    t, wt, wb, tb, tw = t[keep], f[keep, 0], f[keep, 1], f[keep, 2], tw[keep]
    period = 1.0 / ee.natural_hz if math.isfinite(ee.natural_hz) else 1.0
    from .conditioning import stick_slip_period_s

    p_ss = stick_slip_period_s(wb, dt_log)
    seg = float(segment_s) if segment_s is not None else max(1.0, 4.0 * (p_ss if math.isfinite(p_ss) else period))
    n_seg_samples = int(round(seg / dt_log))
    n_seg = int((t.size - 1) // n_seg_samples)
    if n_seg < 1:
        raise CalibrationError(f"the identification window ({t[-1] - t[0]:.3g} s) is shorter than one output-error "
                               f"segment ({seg:.3g} s)")
    if dt_s is None:  # Heun resolves a rate lambda well at dt lambda <= 0.5; dt divides the log's period
        fastest = max(math.sqrt(ee.k / ee.J), rest_stiffness(bitrock, wob_n, r_bit_m) / ee.J, 1e-9)
        dt_s = dt_log / max(1, int(math.ceil(dt_log * fastest / 0.5 - 1e-9)))
    idx = [slice(i * n_seg_samples, (i + 1) * n_seg_samples + 1) for i in range(n_seg)]
    grids = [top_speed_grid(t[s], wt[s], dt_s, period_s=dt_log) for s in idx]
    m = min(g.w_rad_s.size for g in grids)
    w_grid = np.column_stack([g.w_rad_s[:m] for g in grids])
    target = np.column_stack([np.interp(grids[i].t_s[:m] + t[s][0], t[s], wb[s]) for i, s in enumerate(idx)])
    target_tob = np.column_stack([np.interp(grids[i].t_s[:m] + t[s][0], t[s], tb[s]) for i, s in enumerate(idx)])
    w_scale, t_scale = float(np.std(target)), float(np.std(target_tob))
    starts = [(float(wt[s][0]), float(wb[s][0]), float(tw[s][0])) for s in idx]
    ss_tot = float(np.sum((target - target.mean()) ** 2))
    nfev = [0]

    def simulate(theta: FloatArray) -> FloatArray:
        k, J, c = float(np.exp(theta[0])), float(np.exp(theta[1])), float(theta[2])
        model = build_model(_two_node(k, J, max(c, 0.0), 1.0, r_bit_m))
        cm = compile_model(model, bitrock, None, dt_s, dt_log)
        x = np.column_stack([replay_start_state(model, a, b, 0.0, twist_rad=tw0) for a, b, tw0 in starts])
        x = np.ascontiguousarray(x)
        with np.errstate(all="ignore"):
            rec, blow = replay_lanes(cm, x, w_grid, wob_n, w_bound=1e3 * max(1.0, float(np.max(np.abs(w_grid)))))
        nfev[0] += 1
        sim = rec[:, [0, 3], :]
        ok = np.all(np.isfinite(sim), axis=(0, 1))
        out = np.full_like(sim, 1e3)
        if ok.any():
            out[:, :, ok] = _lowpass(sim[:, :, ok], fc, 1.0 / dt_log)
        return out

    def resid(theta: FloatArray) -> FloatArray:
        sim = simulate(theta)
        return np.concatenate([((sim[:, 0] - target) / w_scale).ravel(), ((sim[:, 1] - target_tob) / t_scale).ravel()])

    x0 = np.array([math.log(ee.k), math.log(ee.J), max(ee.c, 0.0)])
    cscale = max(abs(ee.c), 0.05 * 2 * math.sqrt(ee.k * ee.J))  # 5 % damping's worth
    sol = least_squares(resid, x0, bounds=([-np.inf, -np.inf, 0.0], [np.inf, np.inf, np.inf]),
                        x_scale=[0.05, 0.05, cscale], diff_step=[1e-3, 1e-3, 1e-2], max_nfev=max_nfev,
                        method="trf")
    r = sol.fun
    n = r.size
    rss_w = float(np.sum(r[: n // 2] ** 2)) * w_scale**2
    rss = float(r @ r)
    n_eff = max(n * min(1.0, 2.0 * fc / fs), 4.0)  # the low-passed residuals carry ~2 fc independent values a second
    s2 = rss / max(n_eff - 3, 1.0)
    Jm = sol.jac
    try:
        cov = np.linalg.inv(Jm.T @ Jm) * s2
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.nan)
    k, J, c = float(np.exp(sol.x[0])), float(np.exp(sol.x[1])), float(sol.x[2])
    return OutputErrorFit(k=k, J=J, c=c, k_std=k * math.sqrt(max(cov[0, 0], 0.0)),
                          J_std=J * math.sqrt(max(cov[1, 1], 0.0)), c_std=math.sqrt(max(cov[2, 2], 0.0)),
                          r2=float(1.0 - rss_w / ss_tot), rms_rad_s=float(math.sqrt(rss_w / (n // 2))), segments=n_seg,
                          segment_s=float((m - 1) * dt_log), nfev=nfev[0], converged=bool(sol.success))


# --------------------------------------------------------------------------- both, and the string file
def identify_string(t_s: FloatArray, w_top: FloatArray, w_bit: FloatArray, tob_nm: FloatArray, *,
                    bitrock=None, wob_n: float | None = None, r_bit_m: float | None = None,  # noqa: ANN001
                    top_torque_nm: FloatArray | None = None, lowpass_hz: float | None = None,
                    output_error: bool = True, segment_s: float | None = None) -> StringIdentification:
    """Equation error, then (with a law, WOB and bit radius) output error; the top inertia when
    the top torque is given. Warnings for what could mislead (a poor R^2, the fits disagreeing)."""
    ee = equation_error_fit(t_s, w_top, w_bit, tob_nm, lowpass_hz=lowpass_hz)
    warnings: list[str] = []
    oe = None
    if output_error and bitrock is not None and wob_n is not None and r_bit_m is not None:
        oe = output_error_fit(t_s, w_top, w_bit, tob_nm, ee, bitrock, wob_n, r_bit_m, segment_s=segment_s)
    if ee.r2 < 0.8:
        warnings.append(f"the equation-error fit explains only R^2 = {ee.r2:.2f} of the bit's acceleration: the log "
                        "may not excite the string, or the string has several modes in the band (lower "
                        "--identify-lowpass-hz)")
    if ee.c < 0:
        warnings.append(f"the equation-error damping is negative ({ee.c:.3g} N m s/rad): filter phase or friction "
                        "mixed into it; the output-error fit (c >= 0) is the one to use")
    if oe is not None:
        for name, a, b in (("stiffness", ee.k, oe.k), ("bit inertia", ee.J, oe.J)):
            if abs(a - b) > 0.1 * abs(b):
                warnings.append(f"equation-error and output-error {name} differ by {100 * (a / b - 1):+.0f} %: "
                                "one of them is biased (sensor filters, the law, several modes)")
        if not oe.converged:
            warnings.append("the output-error fit did not converge: the equation-error values are unchecked")
    # k and J from the equation error: no law enters it, so what the twin's law gets wrong cannot bias them
    # (the output error's scale is pinned by the simulated TOB, i.e. by the law); c too unless it came out
    # negative (filter phase, friction), where the output error's (c >= 0) refines it
    k, J, c, source = ee.k, ee.J, ee.c, "equation error"
    if ee.c < 0:
        if oe is not None and oe.converged:
            c, source = oe.c, "equation error (k, J), output error (c)"
        else:
            c = 0.0
    top = None
    if top_torque_nm is not None:
        top = top_inertia_fit(t_s, w_top, w_bit, tob_nm, top_torque_nm, ee)
        if top.r2 < 0.5:
            warnings.append(f"the top-inertia fit explains only R^2 = {top.r2:.2f} of the top torque: the drive's "
                            "torque may be a command, not the torque at the shaft")
    return StringIdentification(ee=ee, oe=oe, top=top, k=k, J=J, c=c, source=source, warnings=tuple(warnings))


def string_yaml(k: float, J: float, c: float, r_bit_m: float, *, shear_modulus_pa: float = 85.3e9,
                density_kg_m3: float = 7850.0) -> dict[str, object]:
    """A string YAML (:func:`~drill_twin.config.load_string_config`'s shape) whose two-node chain has
    stiffness ``k`` [N m/rad], bit-end inertia ``J`` [kg m^2] and shaft damping ``c`` [N m s/rad].

    One steel shaft element of stiffness G Jp / L = k carrying :data:`SHAFT_INERTIA_SHARE` of J
    (its inertia sits at the bit node), and a solid "bit" disk holding the rest; damping
    C = beta K with beta = c / k and no damping to ground (alpha = 0).
    """
    if not (k > 0 and J > 0 and c >= 0 and r_bit_m > 0):
        raise CalibrationError(f"cannot write a string for k = {k:.4g} N m/rad, J = {J:.4g} kg m^2, c = {c:.4g} "
                               "N m s/rad: they must be positive (c >= 0)")
    G, rho = float(shear_modulus_pa), float(density_kg_m3)
    j_shaft = SHAFT_INERTIA_SHARE * J
    L = math.sqrt(j_shaft * G / (rho * k))  # rho L Jp = j_shaft and G Jp / L = k
    jp = k * L / G
    d = (32.0 * jp / math.pi) ** 0.25
    lb = 0.1 * L
    db = (32.0 * (J - j_shaft) / (math.pi * rho * lb)) ** 0.25
    return {
        "shear_modulus_pa": G,
        "density_kg_m3": rho,
        "bit_radius_m": float(r_bit_m),
        "rayleigh_alpha_per_s": 0.0,
        "rayleigh_beta_s": float(c / k),
        "lumping": "node",
        "sections": [{"name": f"identified shaft ({k:.6g} N m/rad)", "do_m": float(d), "di_m": 0.0,
                      "length_m": float(L), "elements": 1}],
        "bit": {"do_m": float(db), "di_m": 0.0, "length_m": float(lb)},
    }

