"""Bit-rock law, coupled stochastic process, the Heun step, controllers."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats
from scipy.linalg import expm

from drill_twin.config import (TABLE3, TABLE4, BitRockParams, ControllerConfig, StochasticParams, load_string_config,
                               load_twin_config)
from drill_twin.core.bitrock import bit_torque, ou_exact_step
from drill_twin.core.controllers import (PIController, check_sampled_stability, design_softspeed,
                                         reflection_coefficient)
from drill_twin.core.integrator import StringDynamics
from drill_twin.core.simulate import simulate
from drill_twin.core.string import build_model
from drill_twin.errors import BlowUpError, ConfigError


# ------------------------------------------------------------------ bit-rock law
def test_bit_torque_table2_values():
    p = BitRockParams()
    w = 4 * math.pi  # 120 rpm
    expected = 245e3 * 0.108 * 0.2290 * (math.tanh(0.4687 * w) + 8.0031 * w / (1 + 4.2250 * w * w))
    # the step's tanh is within 3 ulp of libm's, and libm's own differs by platform: 1e-12 is far
    # above both and far below any wrong coefficient (the table's values have 4-5 digits)
    assert bit_torque(w, 245e3, 0.108, p) == pytest.approx(expected, rel=1e-12)
    assert bit_torque(-w, 245e3, 0.108, p) == pytest.approx(-expected, rel=1e-12)
    # steep slope at rest (~5e4 N m s/rad at 245 kN): why explicit steps are ~1 ms
    slope = (bit_torque(1e-6, 245e3, 0.108, p) - bit_torque(-1e-6, 245e3, 0.108, p)) / 2e-6
    assert slope == pytest.approx(245e3 * 0.108 * 0.229 * (0.4687 + 8.0031), rel=1e-6)
    assert 4.5e4 < slope < 5.5e4


def test_stochastic_parameter_checks():
    assert TABLE3.variance == pytest.approx(0.0021, abs=1e-4)
    assert TABLE4.variance == pytest.approx(0.0044, abs=1e-4)
    assert TABLE3.h == pytest.approx(math.sqrt(1 - TABLE3.variance))
    with pytest.raises(ConfigError, match="sqrt\\(2 nu1\\)"):
        StochasticParams(nu1=0.01, nu2=0.2, a0m=0.2)
    with pytest.raises(ConfigError, match="nu1"):
        StochasticParams(nu1=-1.0, nu2=0.01, a0m=0.2)
    with pytest.raises(ConfigError, match="nu2"):
        StochasticParams(nu1=0.3, nu2=0.0, a0m=0.2)


# ------------------------------------------------------------------ the H update
def _frozen_bit_plant(sp: StochasticParams, dt: float) -> StringDynamics:
    """A string whose bit is so heavy that its speed cannot change: H sees a frozen w_b."""
    s = load_string_config(n_pipe_elements=3)
    s = replace(s, bit=replace(s.bit, length_m=1e12), rayleigh_alpha_per_s=0.0)  # alpha M drags every node
    return StringDynamics(build_model(s), BitRockParams(), sp, dt)


def test_h_update_matches_exact_ou_transition_density():
    sp, dt, n_steps, n_real = TABLE4, 1e-3, 200, 3000
    plant = _frozen_bit_plant(sp, dt)
    w = 4 * math.pi
    x0 = plant.rest_state()
    x0[plant.n : 2 * plant.n] = w  # rigid rotation: no spring torque, w_b stays w
    h0 = 0.05
    x0[plant.i_h] = h0
    rng = np.random.default_rng(7)
    out = np.empty(n_real)
    for r in range(n_real):
        x = plant.advance(x0, 0.0, math.sqrt(dt) * rng.standard_normal(n_steps), torque=0.0)
        out[r] = x[plant.i_h]
        assert abs(x[plant.i_bit_w] - w) < 1e-6
    T = n_steps * dt
    kappa = sp.nu1 * w * w
    mean = h0 * math.exp(-kappa * T)
    var = sp.variance * (1 - math.exp(-2 * kappa * T))
    k = 4.0  # judged within 4 sigma / sqrt(N)
    assert abs(out.mean() - mean) < k * math.sqrt(var / n_real)
    assert abs(out.var(ddof=1) - var) < k * var * math.sqrt(2 / (n_real - 1))
    assert stats.kstest((out - mean) / math.sqrt(var), "norm").pvalue > 1e-3
    # the oracle itself: one exact step from the same start has the same law
    exact = ou_exact_step(h0, w, T, sp, np.random.default_rng(8).standard_normal(n_real))
    assert stats.ks_2samp(out, exact).pvalue > 1e-3


def test_h_frozen_while_bit_sticks():
    plant = _frozen_bit_plant(TABLE3, 1e-3)
    x0 = plant.rest_state()
    x0[plant.i_h] = 0.03
    x = plant.advance(x0, 0.0, 0.03 * np.random.default_rng(1).standard_normal(500), torque=0.0)
    assert x[plant.i_h] == 0.03


# ------------------------------------------------------------------ convergence order
def _linear_case(dt: float) -> tuple[StringDynamics, np.ndarray]:
    """WOB = 0 and a held top torque: a linear system with an exact solution (expm)."""
    cfg = load_twin_config(continuous=True)
    return StringDynamics(build_model(cfg.string), cfg.bitrock, None, dt), None


def test_heun_is_second_order_on_an_exact_linear_problem():
    T, torque = 2.0, 5e3
    errs = []
    dts = [8e-3, 4e-3, 2e-3, 1e-3]
    for dt in dts:
        plant, _ = _linear_case(dt)
        n2 = 2 * plant.n
        x0 = plant.rest_state()
        x0[plant.n : n2] = 1.0
        # exact: augmented system [x; u] with u' = 0
        Aug = np.zeros((n2 + 1, n2 + 1))
        Aug[:n2, :n2] = plant.model.A
        Aug[plant.n, n2] = 1.0 / plant.model.inertia[0]
        ex = expm(Aug * T) @ np.concatenate([x0[:n2], [torque]])
        x = plant.advance(x0, 0.0, np.zeros(int(round(T / dt))), torque=torque)
        errs.append(np.abs(x[:n2] - ex[:n2]).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.15), orders


# ------------------------------------------------------------------ reproducibility, blow-up
def test_seeded_stochastic_runs_are_reproducible():
    cfg = replace(load_twin_config(continuous=True), stochastic=TABLE3)
    a = simulate(cfg, 5.0, start="spinup", seed=11)
    b = simulate(cfg, 5.0, start="spinup", seed=11)
    c = simulate(cfg, 5.0, start="spinup", seed=12)
    np.testing.assert_array_equal(a.w_bit, b.w_bit)
    np.testing.assert_array_equal(a.H, b.H)
    assert np.abs(a.H - c.H).max() > 1e-3


def test_unstable_sampled_control_reports_blow_up():
    cfg = load_twin_config(overrides={"control_rate_hz": 40.0})
    assert "UNSTABLE" in check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2)
    with pytest.raises(BlowUpError, match="non-finite"):
        simulate(cfg, 30.0)


def test_default_control_rate_is_stable_without_warning():
    cfg = load_twin_config()
    assert cfg.controller.control_period_s == pytest.approx(0.01)
    assert check_sampled_stability(cfg.controller, cfg.string.ir_kg_m2) is None


# ------------------------------------------------------------------ controllers
def test_torque_limit_with_anti_windup():
    cfg = ControllerConfig(strategy="stiff", torque_limit_nm=20e3, control_period_s=0.01)
    c = PIController(cfg, omega_set=10.0, ir_kg_m2=900.0, impedance=466.5)
    for _ in range(100):
        assert c.update(0.0, 0.01) == 20e3  # saturated
    assert c.z == 0.0  # integral did not wind up while saturated
    free = PIController(replace(cfg, torque_limit_nm=math.inf), 10.0, 900.0, 466.5)
    for _ in range(100):
        free.update(0.0, 0.01)
    assert free.z == pytest.approx(10.0)


def test_set_speed_change_is_bumpless():
    cfg = ControllerConfig(strategy="stiff", control_period_s=0.01)
    c = PIController(cfg, omega_set=12.0, ir_kg_m2=900.0, impedance=466.5)
    c.z = 0.05
    before = c.law(12.0, 0.0, c.z, c.lp)[0]
    c.set_speed(15.0)
    after = c.law(12.0, 0.0, c.z, c.lp)[0]
    assert after == pytest.approx(before, abs=1e-6)


def test_softspeed_design_reproduces_the_papers_gains():
    s = load_string_config()
    d = design_softspeed(s)
    assert s.pipe_impedance == pytest.approx(466.5, abs=0.2)
    assert d.kp == pytest.approx(4 * s.pipe_impedance)
    assert d.kp == pytest.approx(1860.0, rel=5e-3)  # paper: 1.860e3 = 4 Z
    assert d.reading == "kyllingstad"
    assert d.ki == pytest.approx(611.0, rel=0.02)  # paper 0.611e3 (with Ir = 900, inferred)
    fixed = design_softspeed(s, reading="fixed_top_mode")
    assert fixed.ki == pytest.approx(611.0, rel=0.1)
    # Eq. 11 as printed (Jr in the arctan) cannot reach KI = 611 for any Jr
    best = max(design_softspeed(replace(s, ir_kg_m2=j), reading="paper_literal").ki for j in np.geomspace(10, 1e5, 60))
    assert best < 611.0
    # minimum reflection |KP - Z|/(KP + Z) = 0.6 at w = sqrt(KI/Jr)
    w0 = math.sqrt(d.ki / s.ir_kg_m2)
    assert abs(reflection_coefficient(w0, d.kp, d.ki, s.ir_kg_m2, d.impedance)) == pytest.approx(0.6, rel=1e-9)


# ------------------------------------------------------------------ layering
def test_core_and_io_import_no_rclpy():
    code = ("import sys, drill_twin.config, drill_twin.core.simulate, drill_twin.core.controllers, "
            "drill_twin.core.severity, drill_twin.cli.simulate, drill_twin.plotting\n"
            "import importlib, pkgutil, drill_twin.core\n"
            "for m in pkgutil.iter_modules(drill_twin.core.__path__): importlib.import_module('drill_twin.core.' + m.name)\n"
            "try:\n    import drill_twin.io as io\n"
            "    for m in pkgutil.iter_modules(io.__path__): importlib.import_module('drill_twin.io.' + m.name)\n"
            "except ModuleNotFoundError: pass\n"
            "assert 'rclpy' not in sys.modules, [m for m in sys.modules if 'rcl' in m]\n")
    subprocess.run([sys.executable, "-c", code], check=True)
