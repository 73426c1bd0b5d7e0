"""Top-drive controllers (Eq. 6-13): stiff PI, SoftSpeed PI, ZTorque; SoftSpeed design.

One compiled control law, :func:`pi_law`, serves both the paper's continuous-time
controller (its states are integrated with the plant inside the step, see :mod:`.step`) and
the sampled controller (:func:`pi_sample`, zero-order hold, forward-Euler integral), which
the step runs for the Monte Carlo and :meth:`PIController.update` runs for ``controller_node``.

Torque limit: the output is clamped to +-``torque_limit_nm``; anti-windup by conditional
integration (the integral stops while the output is saturated and the error pushes further).

ZTorque (model-notes section 4): string-torque estimate T^ = T_drive - Ir dw_top/dt,
high-passed with time constant tau, e = Omega - w_top - a T^_hp / Z, fed to a PI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from .jit import njit
from numba import types
from numba.extending import overload
from scipy.optimize import brentq

from ..config import ControllerConfig, StringConfig
from ..errors import ConfigError
from .simd import lane, select_gt, splat
from .string import build_model, modal_analysis

__all__ = [
    "PIController",
    "CtrlCoeffs",
    "ctrl_coeffs",
    "pi_law",
    "pi_sample",
    "design_softspeed",
    "SoftSpeedDesign",
    "reflection_coefficient",
    "sampled_stiffness_ratio",
    "delay_stability_limit",
    "check_sampled_stability",
    "bumpless_integral",
]


class CtrlCoeffs(NamedTuple):
    """The PI law's coefficients, in the form the compiled step reads them."""

    omega: float  # set speed [rad/s]
    kp: float  # [N m s/rad]
    ki: float  # [N m/rad]
    limit: float  # torque limit [N m] (inf: none)
    ztorque: float  # 1.0: ZTorque torque feedback on, 0.0: off
    mobility: float  # ZTorque a [-]
    impedance: float  # Z [N m s/rad]
    tau: float  # ZTorque high-pass time constant [s]


def ctrl_coeffs(cfg: ControllerConfig, omega_set: float, impedance: float) -> CtrlCoeffs:
    return CtrlCoeffs(float(omega_set), float(cfg.kp), float(cfg.ki), float(cfg.torque_limit_nm),
                      1.0 if cfg.strategy == "ztorque" else 0.0, float(cfg.mobility), float(impedance),
                      float(cfg.hp_tau_s))


def _sel_gt(a, b, x, y):  # noqa: ANN001, ANN202
    """x where a > b else y: a scalar select, or lane by lane (:func:`~drill_twin.core.simd.select_gt`)."""
    return x if a > b else y


@overload(_sel_gt, inline="always")
def _sel_gt_impl(a, b, x, y):  # noqa: ANN001, ANN202
    if all(isinstance(t, (types.Float, types.Integer)) for t in (a, b, x, y)):
        # lane 0 of the vector select: LLVM makes it one scalar select (exact), and no Python
        # conditional is inlined (numba's SSA pass warns about those)
        return lambda a, b, x, y: lane(select_gt(a, b, x, y), 0)
    return lambda a, b, x, y: select_gt(a, b, x, y)


def _zero_like(x):  # noqa: ANN001, ANN202
    """0.0 of the kind of ``x``: a scalar, or a vector of LANES zeros."""
    return 0.0


@overload(_zero_like, inline="always")
def _zero_like_impl(x):  # noqa: ANN001, ANN202
    if isinstance(x, (types.Float, types.Integer)):
        return lambda x: 0.0
    return lambda x: splat(0.0)


@njit(cache=True, inline="always", error_model="numpy")
def pi_law(cc, w_top, t_hat, z, lp):
    """THE PI law: (torque [N m], dz/dt [rad/s], dlp/dt [N m/s]) at top speed ``w_top`` [rad/s].

    ``t_hat`` is the string-torque estimate at the top [N m] (ZTorque only). Clamped to
    +-limit with conditional integration (the integral stops while the output is saturated
    and the error pushes further). One source for scalars (the sampled PI, ``controller_node``)
    and for the step's SIMD vectors (the continuous PI of LANES realizations at once): the same
    operations in the same order, the selects lane by lane.
    """
    e = cc.omega - w_top
    dlp = _zero_like(w_top)
    if cc.ztorque != 0.0:
        e = e - cc.mobility * (t_hat - lp) / cc.impedance
        dlp = (t_hat - lp) / cc.tau
    u = cc.kp * e + cc.ki * z
    lim = cc.limit
    zero = _zero_like(w_top)
    dz = _sel_gt(u, lim, _sel_gt(e, 0.0, zero, e), _sel_gt(-lim, u, _sel_gt(0.0, e, zero, e), e))
    return _sel_gt(u, lim, lim, _sel_gt(-lim, u, -lim, u)), dz, dlp


@njit(cache=True, inline="always", error_model="numpy")
def pi_sample(cc, period, ir, w_top, prev_w, prev_t, has_prev, z, lp):
    """THE sampled PI update (zero-order hold, forward-Euler integral): (torque, z, lp) after it.

    ZTorque estimates T^ = T_prev - Ir (w - w_prev) / period from the previous applied torque;
    at the first sample (``has_prev`` false) T^ = T_prev and the low-pass starts there.
    """
    t_hat = 0.0
    if cc.ztorque != 0.0:
        if has_prev:
            t_hat = prev_t - ir * (w_top - prev_w) / period
        else:
            t_hat = prev_t
            lp = t_hat
    torque, dz, dlp = pi_law(cc, w_top, t_hat, z, lp)
    return torque, z + period * dz, lp + period * dlp


@njit(cache=True, error_model="numpy")
def _pi_law_py(cc, w_top, t_hat, z, lp):
    return pi_law(cc, w_top, t_hat, z, lp)


@njit(cache=True, error_model="numpy")
def _pi_sample_py(cc, period, ir, w_top, prev_w, prev_t, has_prev, z, lp):
    return pi_sample(cc, period, ir, w_top, prev_w, prev_t, has_prev, z, lp)


class PIController:
    """PI speed controller of the top drive, with optional ZTorque torque feedback.

    A stateful wrapper of the compiled :func:`pi_law` / :func:`pi_sample` that the integrator
    step runs too. State: ``z`` integral of the speed error [rad], ``lp`` low-passed torque
    estimate [N m] (ZTorque only). ``ir_kg_m2`` and ``impedance`` (Z [N m s/rad]) are needed by ZTorque.
    """

    def __init__(self, cfg: ControllerConfig, omega_set: float, ir_kg_m2: float, impedance: float) -> None:
        self.cfg = cfg
        self.ir = float(ir_kg_m2)
        self.impedance = float(impedance)
        self.z = 0.0
        self.lp = 0.0
        self._prev_w: float | None = None
        self._prev_torque = 0.0
        self.cc = ctrl_coeffs(cfg, omega_set, impedance)

    @property
    def omega_set(self) -> float:
        return self.cc.omega

    def law(self, w_top: float, t_hat: float, z: float, lp: float) -> tuple[float, float, float]:
        """:func:`pi_law`: (torque [N m], dz/dt [rad/s], dlp/dt [N m/s]) at speed ``w_top`` [rad/s]."""
        return _pi_law_py(self.cc, float(w_top), float(t_hat), float(z), float(lp))

    def update(self, w_top: float, dt: float, applied_torque: float | None = None) -> float:
        """One sample (:func:`pi_sample`): torque to hold for the next ``dt`` [s] given top speed ``w_top``.

        ZTorque estimates T^ from the previous applied torque (``applied_torque`` if given,
        else the previous command).
        """
        prev_t = self._prev_torque if applied_torque is None else float(applied_torque)
        has_prev = self._prev_w is not None
        torque, self.z, self.lp = _pi_sample_py(self.cc, float(dt), self.ir, float(w_top),
                                                self._prev_w if has_prev else 0.0, prev_t, has_prev,
                                                self.z, self.lp)
        self._prev_w = float(w_top)
        self._prev_torque = torque
        return torque

    def set_speed(self, omega_set: float) -> None:
        """Change the set speed [rad/s] bumplessly: the integral absorbs the KP step."""
        if self.cfg.ki > 0:
            self.z -= self.cfg.kp * (omega_set - self.omega_set) / self.cfg.ki
        self.cc = self.cc._replace(omega=float(omega_set))

    def set_torque_limit(self, torque_limit_nm: float) -> None:
        """Change the drive's torque limit [N m] (inf: none) from the next sample on (the compiled
        coefficients are rebuilt; the integral carries on)."""
        self.cfg = replace(self.cfg, torque_limit_nm=float(torque_limit_nm))
        self.cc = self.cc._replace(limit=float(torque_limit_nm))

    def take_over(self, torque_nm: float, w_prev: float, dt: float) -> None:
        """Carry on from ``torque_nm`` [N m], sent at the top speed ``w_prev`` [rad/s] one period
        ``dt`` [s] ago, bumplessly (:func:`bumpless_integral`)."""
        self.z = bumpless_integral(self.cfg.kp, self.cfg.ki, torque_nm, self.omega_set - w_prev, dt)

    def reset(self, z: float = 0.0, lp: float = 0.0) -> None:
        self.z, self.lp, self._prev_w, self._prev_torque = z, lp, None, 0.0


def reflection_coefficient(w: np.ndarray | float, kp: float, ki: float, ir: float, z: float) -> np.ndarray | float:
    """Drive reflection coefficient r(w) of Eq. 8 (complex)."""
    x = w * ir - ki / w
    return -(kp - z + 1j * x) / (kp + z + 1j * x)


@dataclass(frozen=True)
class SoftSpeedDesign:
    kp: float  # [N m s/rad]
    ki: float  # [N m/rad]
    omega_s: float  # stick-slip frequency used [rad/s]
    impedance: float  # Z [N m s/rad]
    reading: str


def design_softspeed(string: StringConfig, mobility: float = 0.25, reading: str = "kyllingstad") -> SoftSpeedDesign:
    """SoftSpeed gains KP = Z/a, KI = Jr ws^2 (Eq. 9-12) for a string and its Ir.

    Readings of Eq. 11 for the stick-slip frequency ws:

    - ``kyllingstad`` (default): ws = (pi - 2 atan(ws J_bha / Z)) c / (2 l), Eq. 11 with the
      BHA (plus bit) inertia inside the arctan, the form of the paper's source [66]
      (Kyllingstad & Nessjoen). It is a pipe of length l clamped at the top with a lumped
      BHA at the bottom; with Ir = 900 kg m^2 it gives KI = 606 N m/rad against the
      published 611 (KP = 1866 against 1860).
    - ``fixed_top_mode``: ws = the first natural frequency of the discretised string with the
      top clamped (0.80 rad/s with the paper's lumping, KI = 577).
    - ``paper_literal``: Eq. 11 as printed, with Jr in the arctan. It cannot reproduce the
      published KI for any Jr (Jr ws^2 stays below G J_pipe / l ~ 325); for comparison only.
    """
    if not 0 < mobility < 1:
        raise ConfigError(f"mobility a must be in (0, 1), got {mobility}")
    z = string.pipe_impedance
    pipe = string.sections[0]
    c = math.sqrt(string.shear_modulus_pa / string.density_kg_m3)
    l_pipe = pipe.length_m
    if reading == "fixed_top_mode":
        ws = float(modal_analysis(build_model(string), top_fixed=True)[0][0])
    elif reading in ("kyllingstad", "paper_literal"):
        if reading == "kyllingstad":
            j = sum(s.polar_moment_m4 * s.length_m for s in string.sections[1:]) * string.density_kg_m3
            j += string.density_kg_m3 * string.bit.length_m * string.bit.polar_moment_m4
        else:
            j = string.ir_kg_m2
        f = lambda w: w - (math.pi - 2.0 * math.atan(w * j / z)) * c / (2.0 * l_pipe)  # noqa: E731
        ws = brentq(f, 1e-9, math.pi * c / (2.0 * l_pipe) + 1e-9)
    else:
        raise ConfigError(f"unknown SoftSpeed reading '{reading}': fixed_top_mode, kyllingstad or paper_literal")
    return SoftSpeedDesign(kp=z / mobility, ki=string.ir_kg_m2 * ws**2, omega_s=ws, impedance=z, reading=reading)


def sampled_stiffness_ratio(kp: float, dt: float, ir: float) -> float:
    """KP dt / Ir: sampled P control of the top inertia is stable below 2, monotone below 1.

    The top inertia alone under sampled P control obeys w[k+1] = (1 - KP dt/Ir) w[k].
    """
    return kp * dt / ir


def delay_stability_limit(delay_periods: int) -> float:
    """The largest stable KP dt / Ir of sampled P control of the top inertia with a command delay [periods].

    With the command of sample k applied over period k + d, w[k+1] = w[k] - g w[k-d]
    (g = KP dt / Ir): the roots of z^(d+1) - z^d + g stay inside the unit circle for
    g < 2 sin(pi / (2 (2 d + 1))): 2 with no delay, 1 with one period, 0.618 with two.
    """
    d = int(delay_periods)
    if d < 0:
        raise ConfigError(f"command delay must be >= 0 periods, got {delay_periods}")
    return 2.0 * math.sin(math.pi / (2.0 * (2 * d + 1)))


def check_sampled_stability(cfg: ControllerConfig, ir: float, delay_periods: int | None = None,
                            why: str = "") -> str | None:
    """A warning text when the control period is too long for the gains under a command delay, else None.

    ``delay_periods`` (default ``cfg.delay_periods``): periods between a sample and the period
    its command is applied over; ``why`` says where the delay comes from (added to the text).
    The text says what to change: a control rate, a smaller KP or a shorter delay.
    """
    if not cfg.sampled:
        return None
    d = cfg.delay_periods if delay_periods is None else int(delay_periods)
    r = sampled_stiffness_ratio(cfg.kp, cfg.control_period_s, ir)
    lim = delay_stability_limit(d)
    delay = f"a command delay of {d} period{'s' if d != 1 else ''}{why}" if d else "no command delay"
    if r >= lim:
        rate = cfg.kp / (lim * ir)  # [Hz] the control rate where r = lim
        fix = (f"raise control_rate_hz above {rate:.0f} Hz, or lower KP below {lim * ir / cfg.control_period_s:.4g} "
               f"N m s/rad" + (", or shorten the delay (command_delay_periods)" if d else ""))
        return (f"control period {cfg.control_period_s * 1e3:.3g} ms is UNSTABLE for KP = {cfg.kp:g} N m s/rad "
                f"and Ir = {ir:g} kg m^2 with {delay} (KP dt / Ir = {r:.2f} >= {lim:.3g}, the limit with that "
                f"delay): {fix}")
    if r >= 0.75 * lim:
        return (f"control period {cfg.control_period_s * 1e3:.3g} ms is long for KP = {cfg.kp:g} N m s/rad "
                f"with {delay} (KP dt / Ir = {r:.2f} >= {0.75 * lim:.3g}: the top-drive loop rings; stable below "
                f"{lim:.3g})")
    return None


def bumpless_integral(kp: float, ki: float, torque_nm: float, e_prev: float, dt: float) -> float:
    """THE bumpless transfer: the PI integral [rad] that continues ``torque_nm`` [N m] as a PI would.

    A PI that sent ``torque_nm`` at the speed error ``e_prev`` [rad/s] (the sample before) sends
    next ``torque_nm + KP (e - e_prev) + KI dt e_prev`` (its velocity form): the integral
    ``(torque_nm - KP e_prev) / KI + dt e_prev`` gives exactly that. Used wherever a PI takes over
    from another torque source (the plant's internal loop after the controller, a gain or
    strategy change on controller_node). With KI = 0 there is no integral to carry it: 0.
    """
    if ki <= 0:
        return 0.0
    return (float(torque_nm) - kp * float(e_prev)) / ki + float(dt) * float(e_prev)
