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
from numba import njit
from scipy.optimize import brentq

from ..config import ControllerConfig, StringConfig
from ..errors import ConfigError
from .string import build_model, modal_analysis

__all__ = [
    "PIController",
    "CtrlCoeffs",
    "ctrl_coeffs",
    "pi_law",
    "pi_sample",
    "paper_gains",
    "design_softspeed",
    "SoftSpeedDesign",
    "reflection_coefficient",
    "sampled_stiffness_ratio",
    "check_sampled_stability",
]


def paper_gains(strategy: str) -> tuple[float, float]:
    """(KP [N m s/rad], KI [N m/rad]) published by the paper (ZTorque: the stiff PI)."""
    return {"stiff": (120e3, 120e3), "softspeed": (1860.0, 611.0), "ztorque": (120e3, 120e3)}[strategy]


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


@njit(cache=True, inline="always", error_model="numpy")
def pi_law(cc, w_top, t_hat, z, lp):
    """THE PI law: (torque [N m], dz/dt [rad/s], dlp/dt [N m/s]) at top speed ``w_top`` [rad/s].

    ``t_hat`` is the string-torque estimate at the top [N m] (ZTorque only). Clamped to
    +-limit with conditional integration (the integral stops while the output is saturated
    and the error pushes further). Written with selects so that loops over realizations vectorise.
    """
    e = cc.omega - w_top
    dlp = 0.0
    if cc.ztorque != 0.0:
        e -= cc.mobility * (t_hat - lp) / cc.impedance
        dlp = (t_hat - lp) / cc.tau
    u = cc.kp * e + cc.ki * z
    lim = cc.limit
    hi = u > lim
    lo = u < -lim
    dz = (0.0 if e > 0 else e) if hi else ((0.0 if e < 0 else e) if lo else e)
    return (lim if hi else (-lim if lo else u)), dz, dlp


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


def check_sampled_stability(cfg: ControllerConfig, ir: float) -> str | None:
    """A warning text when the control period is too long for the gains, else None."""
    if not cfg.sampled:
        return None
    r = sampled_stiffness_ratio(cfg.kp, cfg.control_period_s, ir)
    if r >= 2.0:
        return (f"control period {cfg.control_period_s * 1e3:.3g} ms is UNSTABLE for KP = {cfg.kp:g} N m s/rad "
                f"and Ir = {ir:g} kg m^2 (KP dt / Ir = {r:.2f} >= 2): raise the control rate above "
                f"{cfg.kp / (2 * ir):.0f} Hz")
    if r >= 1.5:
        return (f"control period {cfg.control_period_s * 1e3:.3g} ms is long for KP = {cfg.kp:g} N m s/rad "
                f"(KP dt / Ir = {r:.2f} >= 1.5: the top-drive loop rings at the Nyquist frequency; stable below 2)")
    return None


def with_paper_gains(cfg: ControllerConfig) -> ControllerConfig:
    kp, ki = paper_gains(cfg.strategy)
    return replace(cfg, kp=kp, ki=ki)
