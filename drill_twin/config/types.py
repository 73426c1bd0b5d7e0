"""The twin's configuration: frozen, validated dataclasses (no file I/O).

:class:`TwinConfig` holds a :class:`StringConfig` (its :class:`Section` list), the
:class:`BitRockParams`, the optional :class:`StochasticParams` and the :class:`ControllerConfig`;
each checks its own values when built. Units are SI unless the field name says otherwise.
The defaults come from the one parameter schema (:mod:`drill_twin.params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ..errors import ConfigError
from ..params import PARAMS_BY_NAME, STRATEGIES, TABLE3_CP, TABLE4_CP, defaults

__all__ = ["LAWS", "Section", "StringConfig", "BitRockParams", "StochasticParams", "ControllerConfig", "TwinConfig",
           "TABLE3", "TABLE4"]


def _positive(owner: str, name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{owner}.{name} must be a positive finite number [{unit}], got {value!r}")


def _nonneg(owner: str, name: str, value: float, unit: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{owner}.{name} must be >= 0 and finite [{unit}], got {value!r}")


_DEFAULT = defaults()  # dataclass defaults come from the one schema (params.py)


@dataclass(frozen=True)
class Section:
    """One drill-string section (Table 1 row)."""

    name: str
    do_m: float
    di_m: float
    length_m: float
    elements: int = 1

    def __post_init__(self) -> None:
        for f, u in (("do_m", "m"), ("length_m", "m")):
            _positive(f"section '{self.name}'", f, getattr(self, f), u)
        _nonneg(f"section '{self.name}'", "di_m", self.di_m, "m")
        if self.di_m >= self.do_m:
            raise ConfigError(f"section '{self.name}': di_m ({self.di_m}) must be smaller than do_m ({self.do_m})")
        if not isinstance(self.elements, int) or self.elements < 1:
            raise ConfigError(f"section '{self.name}': elements must be an integer >= 1, got {self.elements!r}")

    @property
    def polar_moment_m4(self) -> float:
        """J = pi/32 (Do^4 - Di^4) [m^4]."""
        return math.pi / 32.0 * (self.do_m**4 - self.di_m**4)


@dataclass(frozen=True)
class StringConfig:
    """Drill string geometry, material and damping (Table 1), plus the top-drive inertia."""

    sections: tuple[Section, ...]
    bit: Section
    shear_modulus_pa: float = 85.3e9
    density_kg_m3: float = 7850.0
    bit_radius_m: float = 0.108
    rayleigh_alpha_per_s: float = 0.25
    rayleigh_beta_s: float = 0.01
    ir_kg_m2: float = _DEFAULT["ir_kg_m2"]
    lumping: str = "node"

    def __post_init__(self) -> None:
        if self.lumping not in ("node", "half"):
            raise ConfigError(f"string.lumping must be 'node' (the paper's Eq. 2) or 'half', got {self.lumping!r}")
        if not self.sections:
            raise ConfigError("string config needs at least one section")
        for f, u in (("shear_modulus_pa", "Pa"), ("density_kg_m3", "kg/m^3"), ("bit_radius_m", "m"), ("ir_kg_m2", "kg m^2")):
            _positive("string", f, getattr(self, f), u)
        _nonneg("string", "rayleigh_alpha_per_s", self.rayleigh_alpha_per_s, "1/s")
        _nonneg("string", "rayleigh_beta_s", self.rayleigh_beta_s, "s")

    def with_pipe_elements(self, n: int) -> "StringConfig":
        """Same string with the first (drill-pipe) section split into ``n`` elements."""
        first = replace(self.sections[0], elements=int(n))
        return replace(self, sections=(first,) + self.sections[1:])

    @property
    def pipe_impedance(self) -> float:
        """Drill-pipe torsional impedance Z = J_p sqrt(rho G) [N m s/rad] (Eq. 9)."""
        return self.sections[0].polar_moment_m4 * math.sqrt(self.density_kg_m3 * self.shear_modulus_pa)


LAWS: tuple[str, ...] = PARAMS_BY_NAME["bitrock_law"].choices


@dataclass(frozen=True)
class BitRockParams:
    """Bit-rock law: Eq. 5 (``law='eq5'``, Table 2 defaults) or a static-friction family.

    ``stribeck``: static ``mu_s``, Coulomb ``mu_c``, decay speed ``v_s_rad_s``, viscous
    ``viscous_s_rad``; ``linear``: ``mu_s`` weakening by ``gamma_s_rad`` per rad/s down to
    ``mu_min``. Both regularise sgn(w) as tanh(w / ``sign_eps_rad_s``). The formulas are in
    :mod:`drill_twin.core.bitrock`.
    """

    a0: float = _DEFAULT["a0"]
    a1: float = _DEFAULT["a1"]
    a2: float = _DEFAULT["a2"]
    a3: float = _DEFAULT["a3"]
    law: str = _DEFAULT["bitrock_law"]
    mu_s: float = _DEFAULT["mu_s"]
    mu_c: float = _DEFAULT["mu_c"]
    v_s_rad_s: float = _DEFAULT["v_s_rad_s"]
    viscous_s_rad: float = _DEFAULT["viscous_s_rad"]
    gamma_s_rad: float = _DEFAULT["gamma_s_rad"]
    mu_min: float = _DEFAULT["mu_min"]
    sign_eps_rad_s: float = _DEFAULT["sign_eps_rad_s"]

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ConfigError(f"bitrock_law '{self.law}': choose one of {', '.join(LAWS)}")
        for f, u in (("a0", "-"), ("a1", "s/rad"), ("a2", "s/rad"), ("a3", "s^2/rad^2"), ("mu_s", "-"), ("mu_c", "-"),
                     ("viscous_s_rad", "s/rad"), ("gamma_s_rad", "s/rad"), ("mu_min", "-")):
            _nonneg("bit_rock", f, getattr(self, f), u)
        _positive("bit_rock", "v_s_rad_s", self.v_s_rad_s, "rad/s")
        _positive("bit_rock", "sign_eps_rad_s", self.sign_eps_rad_s, "rad/s")


@dataclass(frozen=True)
class StochasticParams:
    """Coupled-process parameters (Eq. 14-18): A0(t) = a0m (h + H(t))^2."""

    nu1: float
    nu2: float
    a0m: float

    def __post_init__(self) -> None:
        _positive("stochastic", "nu1", self.nu1, "s^2/rad^2")
        _positive("stochastic", "nu2", self.nu2, "s/rad")
        _nonneg("stochastic", "a0m", self.a0m, "-")
        bound = math.sqrt(2.0 * self.nu1)
        if self.nu2 >= bound:
            raise ConfigError(
                f"stochastic.nu2 = {self.nu2} s/rad must be below sqrt(2 nu1) = {bound:.6g} s/rad "
                f"(else h = sqrt(1 - nu2^2/(2 nu1)) is not real); lower nu2 or raise nu1"
            )

    @property
    def variance(self) -> float:
        """Stationary variance of H: nu2^2 / (2 nu1) [-]."""
        return self.nu2**2 / (2.0 * self.nu1)

    @property
    def h(self) -> float:
        """h = sqrt(1 - nu2^2/(2 nu1)), so that E[(h + H)^2] = 1."""
        return math.sqrt(1.0 - self.variance)


TABLE3 = StochasticParams(**TABLE3_CP)
TABLE4 = StochasticParams(**TABLE4_CP)


@dataclass(frozen=True)
class ControllerConfig:
    """Top-drive PI controller (stiff, SoftSpeed, ZTorque).

    ``control_period_s = 0`` is the paper's continuous-time controller; a positive value
    samples it with a zero-order hold. ``torque_limit_nm = inf`` is an ideal drive.
    ``delay_periods``: the command computed from sample k is applied over period k + delay_periods
    (the latency rule of docs/ros.md; sampled control only).
    """

    strategy: str = _DEFAULT["strategy"]
    kp: float = _DEFAULT["stiff.kp"]  # [N m s/rad]
    ki: float = _DEFAULT["stiff.ki"]  # [N m/rad]
    torque_limit_nm: float = math.inf
    control_period_s: float = 0.0
    mobility: float = _DEFAULT["ztorque.mobility"]  # ZTorque torque-feedback weight a [-]
    hp_tau_s: float = _DEFAULT["ztorque.hp_tau_s"]  # ZTorque high-pass time constant [s]
    delay_periods: int = 0  # command delay [control periods]

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"unknown controller '{self.strategy}': choose one of {', '.join(STRATEGIES)}")
        _nonneg("controller", "kp", self.kp, "N m s/rad")
        _nonneg("controller", "ki", self.ki, "N m/rad")
        _nonneg("controller", "control_period_s", self.control_period_s, "s")
        if not (self.torque_limit_nm > 0):
            raise ConfigError(f"controller.torque_limit_nm must be > 0 [N m] (inf = unlimited), got {self.torque_limit_nm!r}")
        _nonneg("controller", "mobility", self.mobility, "-")
        _positive("controller", "hp_tau_s", self.hp_tau_s, "s")
        if isinstance(self.delay_periods, bool) or not isinstance(self.delay_periods, int) or not (
                0 <= self.delay_periods <= 100):
            raise ConfigError(f"controller.delay_periods must be a whole number of control periods in [0, 100], "
                              f"got {self.delay_periods!r}")
        if self.delay_periods and not self.sampled:
            raise ConfigError(f"a command delay ({self.delay_periods} periods) needs a sampled controller: "
                              f"give a control rate (control_period_s > 0)")

    @property
    def sampled(self) -> bool:
        return self.control_period_s > 0.0


@dataclass(frozen=True)
class TwinConfig:
    """Everything one run of the twin needs."""

    string: StringConfig
    bitrock: BitRockParams = field(default_factory=BitRockParams)
    stochastic: StochasticParams | None = None
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    set_speed_rpm: float = _DEFAULT["set_speed_rpm"]
    wob_kn: float = _DEFAULT["wob_kn"]
    dt_s: float = _DEFAULT["dt_s"]
    seed: int = _DEFAULT["seed"]
    dmm_rate_hz: float = _DEFAULT["dmm_rate_hz"]

    def __post_init__(self) -> None:
        _nonneg("twin", "set_speed_rpm", self.set_speed_rpm, "rpm")
        _nonneg("twin", "wob_kn", self.wob_kn, "kN")
        _positive("twin", "dt_s", self.dt_s, "s")
        _positive("twin", "dmm_rate_hz", self.dmm_rate_hz, "Hz")
        if self.controller.sampled:
            ratio = self.controller.control_period_s / self.dt_s
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ConfigError(
                    f"control period {self.controller.control_period_s} s must be a whole multiple of dt_s = {self.dt_s} s"
                )

    @property
    def omega_set(self) -> float:
        """Set speed [rad/s]."""
        return self.set_speed_rpm * math.pi / 30.0

    @property
    def wob_n(self) -> float:
        return self.wob_kn * 1e3


# --------------------------------------------------------------------------- loading
