"""A live twin that follows the rig from its surface data: an ensemble Kalman filter.

The members are realizations of the stochastic twin (mechanics, the coupled process H), all
advanced together by the one compiled step (:func:`~drill_twin.core.step.advance`, mode HELD)
holding the measured top torque over each control period; their Wiener increments come from
seeded counter-based streams drawn inside the step, so the coupled process (CP-SDE) is the
filter's process noise. At every surface sample two scalar observations update the members
(serial ensemble square-root updates, Whitaker & Hamill 2002): the top-drive torque balance
(the string's torque on the top drive over the period, measured torque - Ir x the measured top
speed's change / period, against each member's: the top element's twist) and the top speed.

The rock's strength is an augmented state: each member carries an offset ``b`` of the coupled
process's mean, so its bit-rock magnitude is ``a0m (h + b + H')^2`` (Eq. 14-18 with H' the
zero-mean coupled process). ``b`` is a slow random walk (``rock_walk_per_sqrt_s``), updated by
the filter like the rest of the state; ``rock_factor = ((h + b) / h)^2`` is the strength relative
to the model's (1.2: the rock is 20 % stronger). The step integrates H = b + H' with the coupled
process's drift towards 0; the estimator adds back ``b (1 - exp(-nu1 int w_b^2 dt))`` after each
integrator step (the step is called once per integrator step, not once per period), so that H
relaxes towards ``b`` instead (the exact mean of the process over the step at a bit speed linear
within it). Per step, not per period: at 30 rad/s the process relaxes in 3.4 ms (nu1 w_b^2 =
290/s), so a correction once per 10 ms period left the law seeing H near 0, the nominal rock,
through the slips, and the filter compensated with a rock 1.32 x for a 1.2 x truth. The law
itself and the step are not copied here.

The update works on physical coordinates: the element twists (phi[e-1] - phi[e]), the node
speeds, H and b; each member's top angle is kept (absolute angles are unobservable and differ
between members), the angles rebuilt from the twists. After it the bit speed is clipped at
``min_bit_speed_rad_s`` (a stuck bit does not turn backwards) and b to its bounds.

No rclpy here: ``estimator_node`` and ``drill-twin estimate`` feed :meth:`EnsembleEstimator.step`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..config import ControllerConfig, TwinConfig
from ..errors import ConfigError
from .bitrock import bit_torque, burn_in_h
from .normals import NormalStream
from .step import HELD, SAMPLED, advance, compile_model, compile_twin, controller_coeffs, speed_bound

__all__ = ["EstimatorConfig", "Estimate", "EnsembleEstimator", "prior_snapshots", "running_severity", "can_join"]


def _pos(name: str, v: float, unit: str) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ConfigError(f"estimator.{name} must be a finite number > 0 [{unit}], got {v!r}")


@dataclass(frozen=True)
class EstimatorConfig:
    """The filter's own settings (the twin's are a :class:`~drill_twin.config.TwinConfig`).

    ``members``: ensemble size (a multiple of 8 uses the step's vectors fully);
    ``torque_noise_nm``: std of the torque-balance observation's error [N m] (``inf``: top speed
    only; see docs/estimation.md);
    ``speed_noise_rad_s``: std of the top-speed observation error [rad/s], mostly model error:
    the update runs at every surface sample (100 Hz), and a value near a sensor's noise collapses
    the ensemble onto a wrong state (measured: 0.02 rad/s diverges, 1-10 rad/s track; see
    docs/estimation.md); ``inflation``: factor on the anomalies before each sample's updates [-]
    (1.001 a sample, 100 times a second: it keeps the stick-slip's spread; 1.002 already did worse);
    ``rock_walk_per_sqrt_s``: std of the rock-strength offset's random walk [1/sqrt(s)];
    ``rock_prior_std``: std of the members' initial offsets [-]; ``rock_bound``: |b| limit [-];
    ``min_bit_speed_rad_s``: the members' bit speed is clipped from below here [rad/s];
    ``severity_window_s``: window of the running severity [s]; ``prior_spinup_s`` and
    ``prior_spacing_s``: the prior's model run (spin-up, then one snapshot per spacing) [s];
    ``seed``: the members' noise streams, the prior's run and the offsets' draws.
    """

    members: int = 128
    torque_noise_nm: float = 500.0
    speed_noise_rad_s: float = 3.0
    inflation: float = 1.001
    rock_walk_per_sqrt_s: float = 0.003
    rock_prior_factor: float = 1.0
    rock_prior_std: float = 0.08
    rock_bound: float = 0.5
    min_bit_speed_rad_s: float = -0.5
    severity_window_s: float = 60.0
    prior_spinup_s: float = 30.0
    prior_spacing_s: float = 0.53
    seed: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.members, int) and 2 <= self.members <= 4096):
            raise ConfigError(f"estimator.members must be an integer in [2, 4096], got {self.members!r}")
        for name, unit in (("speed_noise_rad_s", "rad/s"), ("rock_walk_per_sqrt_s", "1/sqrt(s)"),
                           ("rock_prior_factor", "-"), ("rock_prior_std", "-"), ("rock_bound", "-"),
                           ("severity_window_s", "s"),
                           ("prior_spinup_s", "s"), ("prior_spacing_s", "s")):
            _pos(name, getattr(self, name), unit)
        if not (isinstance(self.torque_noise_nm, (int, float)) and self.torque_noise_nm > 0):  # inf: off
            raise ConfigError(f"estimator.torque_noise_nm must be a number > 0 [N m] (inf: no torque-balance "
                              f"update), got {self.torque_noise_nm!r}")
        if not (math.isfinite(self.inflation) and 1.0 <= self.inflation <= 2.0):
            raise ConfigError(f"estimator.inflation must be in [1, 2], got {self.inflation!r}")
        if not math.isfinite(self.min_bit_speed_rad_s):
            raise ConfigError(f"estimator.min_bit_speed_rad_s must be finite, got {self.min_bit_speed_rad_s!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32):
            raise ConfigError(f"estimator.seed must be an integer in [0, 2^32), got {self.seed!r}")


@dataclass(frozen=True)
class Estimate:
    """The filter's estimate after one sample (SI): ensemble mean and std of the bit speed
    [rad/s], mean torque on bit [N m], running severity over the window [-] (NaN before any
    sample), relative rock strength (mean, std) [-]."""

    t_s: float
    bit_speed_rad_s: float
    bit_speed_std_rad_s: float
    tob_nm: float
    severity: float
    rock_factor: float
    rock_factor_std: float


def _held_config(cfg: TwinConfig) -> TwinConfig:
    if cfg.stochastic is None:
        raise ConfigError("the estimator needs a stochastic twin (its process noise): give --stochastic "
                          "table3|table4|FILE or stochastic: true in the params file")
    return cfg


def _sampled(cfg: TwinConfig, period_s: float) -> TwinConfig:
    c = cfg.controller
    return replace(cfg, controller=ControllerConfig(strategy=c.strategy, kp=c.kp, ki=c.ki,
                                                    torque_limit_nm=c.torque_limit_nm, control_period_s=period_s,
                                                    mobility=c.mobility, hp_tau_s=c.hp_tau_s))


def prior_snapshots(cfg: TwinConfig, period_s: float, n: int, *, spinup_s: float = 30.0, spacing_s: float = 0.53,
                    seed: int = 0) -> NDArray[np.float64]:
    """``n`` states (S, n) of one run of the model: snapshots every ``spacing_s`` after ``spinup_s``.

    The run is the stochastic twin under ``cfg``'s controller sampled at ``period_s``, from rest
    (the spin-up start), its noise from stream (seed, 1, 0); the snapshots sample the states
    the model visits (stick-slip phases included), which is what the filter starts from
    without knowing the rig's state.
    """
    scfg = _sampled(_held_config(cfg), period_s)
    cm = compile_twin(scfg, period_s)
    S = cm.layout.size
    x = np.zeros((S, 1))
    g = NormalStream(int(seed), 1, 0)
    x[cm.layout.h, 0] = burn_in_h(g, scfg.omega_set, scfg.stochastic)
    streams = np.array([g.words()], dtype=np.uint64)
    cc = controller_coeffs(scfg)
    ctrl = np.zeros((4, 1))
    blow = np.full(1, -1, dtype=np.int64)
    wb = speed_bound(scfg.omega_set)
    every = max(1, int(round(spacing_s / cm.period_s)))
    advance(cm, x, scfg.wob_n, int(round(spinup_s / cm.period_s)), mode=SAMPLED, cc=cc, ctrl=ctrl, streams=streams,
            w_bound=wb, blow=blow)
    out = np.empty((S, n))
    for i in range(n):
        advance(cm, x, scfg.wob_n, every, mode=SAMPLED, cc=cc, ctrl=ctrl, streams=streams, w_bound=wb, blow=blow)
        out[:, i] = x[:, 0]
    if blow[0] >= 0:
        raise ConfigError("the prior's model run blew up: check the twin's parameters (control rate, gains)")
    return out


def can_join(top_speed_rad_s: float, omega_set: float) -> bool:
    """Whether the filter may start at a sample with this top speed [rad/s]: at least half the model's
    set speed [rad/s]. The prior is snapshots of a running twin; a rig at rest or spinning up from rest
    is outside it (members spinning at the set speed, updated towards a standing top, collapse onto a
    wrong state: measured RMS 7.9 rad/s after a start at rest). The stiff drive reaches it in ~30 ms."""
    return math.isfinite(top_speed_rad_s) and abs(top_speed_rad_s) >= 0.5 * abs(omega_set)


def running_severity(w: NDArray[np.float64], omega: float) -> float:
    """(max - min) / (2 omega) of ``w`` (Eq. 33); NaN when empty or omega <= 0."""
    if w.size == 0 or not omega > 0:
        return math.nan
    return float((np.max(w) - np.min(w)) / (2.0 * omega))


def _serial_update(m: NDArray[np.float64], A: NDArray[np.float64], hA: NDArray[np.float64], innov: float,
                   r: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One scalar observation's ensemble square-root update (Whitaker & Hamill 2002): the mean ``m`` (K,)
    and anomalies ``A`` (K, N) given the observation's anomalies ``hA`` (N,), the innovation (observed
    - predicted mean) and the error variance ``r``."""
    N = A.shape[1]
    s = float(hA @ hA) / (N - 1) + r
    K = (A @ hA) / ((N - 1) * s)
    alpha = 1.0 / (1.0 + math.sqrt(r / s))
    return m + K * innov, A - alpha * np.outer(K, hA)


class EnsembleEstimator:
    """The ensemble of stochastic twins and its update; one :meth:`step` per surface sample.

    ``cfg``: the model (string, law, coupled process, WOB, set speed); ``period_s``: the
    surface sampling period (the control period, 10 ms at 100 Hz); ``x0``: the members' initial
    states (S, members), default :func:`prior_snapshots`.
    """

    def __init__(self, cfg: TwinConfig, ecfg: EstimatorConfig, period_s: float,
                 x0: NDArray[np.float64] | None = None) -> None:
        self.cfg = _held_config(cfg)
        self.ecfg = ecfg
        self.cm = compile_twin(cfg, period_s)
        self.period_s = self.cm.period_s
        # the same step, one integrator step per call: the rock offset's correction after each
        self._cm1 = compile_model(self.cm.model, cfg.bitrock, cfg.stochastic, cfg.dt_s, cfg.dt_s)
        if self._cm1.n_sub != 1 or abs(self._cm1.period_s * self.cm.n_sub - self.period_s) > 1e-12 * self.period_s:
            raise ConfigError(f"the estimator needs a surface period that is a whole number of integrator steps "
                              f"(dt_s {cfg.dt_s!r}, period {period_s!r})")
        lay = self.cm.layout
        self.lay = lay
        n = lay.n
        N = ecfg.members
        if x0 is None:
            x0 = prior_snapshots(cfg, self.period_s, N, spinup_s=ecfg.prior_spinup_s, spacing_s=ecfg.prior_spacing_s,
                                 seed=ecfg.seed)
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (lay.size, N):
            raise ConfigError(f"the estimator's initial members must be ({lay.size}, {N}), got {x0.shape}")
        self.x = np.ascontiguousarray(x0.copy())
        self.x[lay.z] = 0.0
        self.x[lay.lp] = 0.0
        sp = cfg.stochastic
        self._sp = sp
        self._rng = np.random.Generator(np.random.Philox(key=[int(ecfg.seed), 0x455354]))
        b0 = sp.h * (math.sqrt(ecfg.rock_prior_factor) - 1.0)
        self.b = self._rng.normal(b0, ecfg.rock_prior_std, N).clip(-ecfg.rock_bound, ecfg.rock_bound)
        # H = b + H': the members' coupled process about their own mean
        self.x[lay.h] = self.x[lay.h] + self.b
        self.streams = np.array([NormalStream(int(ecfg.seed), 2, r).words() for r in range(N)], dtype=np.uint64)
        self.ctrl = np.zeros((4, N))
        self.blow = np.full(N, -1, dtype=np.int64)
        self._wmax = np.full(N, -np.inf)
        self._wmin = np.full(N, np.inf)
        self.w_bound = speed_bound(cfg.omega_set)
        self.t_s = 0.0
        self.samples = 0
        nwin = int(round(ecfg.severity_window_s / self.period_s))
        self._hist_w: deque[float] = deque(maxlen=nwin)
        self._hist_top: deque[float] = deque(maxlen=nwin)
        self._walk = ecfg.rock_walk_per_sqrt_s * math.sqrt(self.period_s)
        self._r_obs = ecfg.speed_noise_rad_s ** 2
        self._r_torque = ecfg.torque_noise_nm ** 2
        self._top_prev = np.zeros(N)  # the members' top speeds at the previous sample (after its update)
        self._y_prev: float | None = None  # the top speed measured at the previous sample
        self._n = n

    # ------------------------------------------------------------------ the filter
    def forecast(self, torque_nm: float) -> None:
        """Advance every member one period holding ``torque_nm`` [N m] at the top (no update)."""
        lay = self.lay
        x = self.x
        self._top_prev[:] = x[lay.top_w]
        self.ctrl[3] = float(torque_nm)
        cm1 = self._cm1
        nu1dt = self._sp.nu1 * cm1.period_s * 0.5
        w0 = x[lay.bit_w].copy()
        for k in range(self.cm.n_sub):
            advance(cm1, x, self.cfg.wob_n, 1, mode=HELD, ctrl=self.ctrl, streams=self.streams, w_bound=self.w_bound,
                    blow=self.blow, wmax=self._wmax, wmin=self._wmin, rec0=self.samples * self.cm.n_sub + k)
            w1 = x[lay.bit_w]
            x[lay.h] += self.b * -np.expm1(-nu1dt * (w0 * w0 + w1 * w1))
            w0[:] = w1
        if self._walk > 0:
            db = self._rng.normal(0.0, self._walk, self.b.size)
            self.b += db
            x[lay.h] += db
        self._repair()
        self.samples += 1
        self.t_s = self.samples * self.period_s

    def _repair(self) -> None:
        """A member that blew up (non-finite, beyond the speed bound) restarts as a copy of a sound one."""
        bad = self.blow >= 0
        if not bad.any():
            return
        good = np.flatnonzero(~bad & np.isfinite(self.x).all(axis=0))
        if good.size == 0:
            raise FloatingPointError("every member of the ensemble blew up")
        src = self._rng.choice(good, size=int(bad.sum()))
        self.x[:, bad] = self.x[:, src]
        self.b[bad] = self.b[src]
        self._top_prev[bad] = self._top_prev[src]
        self.blow[bad] = -1

    def update(self, top_speed_rad_s: float) -> None:
        """Serial ensemble square-root updates: the top-drive torque balance (when the previous sample
        was measured too), then the measured top speed [rad/s]."""
        lay = self.lay
        n = self._n
        x = self.x
        N = x.shape[1]
        # physical coordinates: twists (n-1), speeds (n), H, b
        z = np.empty((2 * n + 1, N))
        z[: n - 1] = x[0: n - 1] - x[1: n]
        z[n - 1: 2 * n - 1] = x[lay.w]
        z[2 * n - 1] = x[lay.h] - self.b
        z[2 * n] = self.b
        m = z.mean(axis=1)
        A = (z - m[:, None]) * self.ecfg.inflation
        iy = n - 1  # the top speed's row in z
        y = float(top_speed_rad_s)
        if self._y_prev is not None and math.isfinite(self._r_torque):
            # the string's torque on the top drive over the period: T - Ir dw_top/dt (T, held by the
            # members as measured, cancels in the innovation)
            g = -self.cm.model.ir / self.period_s
            hx = g * (m[iy] + A[iy] - self._top_prev)
            hm = float(hx.mean())
            m, A = _serial_update(m, A, hx - hm, g * (y - self._y_prev) - hm, self._r_torque)
        m, A = _serial_update(m, A, A[iy].copy(), y - float(m[iy]), self._r_obs)
        z = m[:, None] + A
        # back to the state
        b = np.clip(z[2 * n], -self.ecfg.rock_bound, self.ecfg.rock_bound)
        phi0 = x[0].copy()
        x[1:n] = phi0 - np.cumsum(z[: n - 1], axis=0)
        x[lay.w] = z[n - 1: 2 * n - 1]
        np.maximum(x[lay.bit_w], self.ecfg.min_bit_speed_rad_s, out=x[lay.bit_w])
        x[lay.h] = z[2 * n - 1] + b
        self.b = b

    def step(self, torque_nm: float, top_speed_rad_s: float | None) -> Estimate:
        """One surface sample: forecast over the period that ended holding ``torque_nm`` [N m]
        (the torque applied over it), then update with the top speed measured at its end
        (``None``: forecast only, the open-loop twin). Returns the estimate at the sample."""
        self.forecast(torque_nm)
        if top_speed_rad_s is not None:
            self.update(top_speed_rad_s)
            self._hist_top.append(float(top_speed_rad_s))
        self._y_prev = None if top_speed_rad_s is None else float(top_speed_rad_s)
        est = self.estimate()
        self._hist_w.append(est.bit_speed_rad_s)
        return replace(est, severity=self.severity())

    def severity(self) -> float:
        """Running severity of the mean bit speed over the window, against the mean measured top speed
        over it (the model's set speed when no top speed was given)."""
        omega = float(np.mean(self._hist_top)) if self._hist_top else self.cfg.omega_set
        return running_severity(np.asarray(self._hist_w), omega)

    def estimate(self) -> Estimate:
        lay = self.lay
        wb = self.x[lay.bit_w]
        H = self.x[lay.h]
        tob = bit_torque(wb, self.cfg.wob_n, self.cm.model.bit_radius_m, self.cfg.bitrock, H=H, stochastic=self._sp)
        h = self._sp.h
        rf = ((h + self.b) / h) ** 2
        return Estimate(t_s=self.t_s, bit_speed_rad_s=float(wb.mean()), bit_speed_std_rad_s=float(wb.std(ddof=1)),
                        tob_nm=float(np.mean(tob)), severity=math.nan, rock_factor=float(rf.mean()),
                        rock_factor_std=float(rf.std(ddof=1)))
