"""The paper's deterministic claims (model-notes section 8, items 1-2), bistability, and the
fixed-step path against scipy's solve_ivp."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from drill_twin.config import load_twin_config
from drill_twin.core.plant import make_dynamics
from drill_twin.core.simulate import simulate


def _sss(strategy: str, wob_kn: float, start: str = "spinup", **ov) -> float:
    cfg = load_twin_config(continuous=True, overrides={"strategy": strategy, "wob_kn": wob_kn, **ov})
    return simulate(cfg, 150.0, start=start, window_s=60.0).severity


@pytest.mark.parametrize(("strategy", "wob_kn", "severe"), [
    ("stiff", 245.0, True),
    ("stiff", 191.0, False),
    ("softspeed", 245.0, False),
    ("softspeed", 191.0, False),
])
def test_field_points(strategy, wob_kn, severe):
    s = _sss(strategy, wob_kn)
    assert (s > 0.8) is severe, s
    if strategy == "stiff" and severe:
        assert 1.0 < s < 1.3  # model-notes' quick check: ~1.1


def test_stick_slip_period_near_8_s():
    cfg = load_twin_config(continuous=True)
    r = simulate(cfg, 150.0)
    m = r.t > 90
    w = r.w_bit[m] - r.omega_set
    crossings = r.t[m][1:][(w[:-1] < 0) & (w[1:] >= 0)]
    assert 7.0 < np.diff(crossings).mean() < 9.0


@pytest.mark.parametrize("wob_kn", [245.0, 300.0])
def test_bistability_equilibrium_start_stays_smooth(wob_kn):
    """Same point, two starts: spin-up falls into stick-slip, the pre-twisted steady rotation stays."""
    assert _sss("stiff", wob_kn, start="spinup") > 0.8
    assert _sss("stiff", wob_kn, start="equilibrium") < 0.05


def test_sampled_default_rate_matches_continuous():
    """100 Hz sampled control (the ROS default) reproduces the paper's continuous result."""
    for wob in (245.0, 191.0):
        cont = _sss("stiff", wob)
        cfg = load_twin_config(overrides={"wob_kn": wob})
        assert simulate(cfg, 150.0).severity == pytest.approx(cont, abs=0.02)


@pytest.mark.parametrize(("strategy", "wob_kn"), [("stiff", 245.0), ("stiff", 191.0), ("softspeed", 245.0),
                                                  ("ztorque", 245.0)])
def test_fixed_step_matches_solve_ivp(strategy, wob_kn):
    """Heun at dt = 1 ms against DOP853 at rtol 1e-10 over 30 s (stick-slip included):
    bit speed within 2e-3 rad/s (0.016 % of the 12.6 rad/s set speed), top speed too after
    the initial set-speed step."""
    cfg = load_twin_config(continuous=True, overrides={"strategy": strategy, "wob_kn": wob_kn})
    T = 30.0
    r = simulate(cfg, T)
    p = make_dynamics(cfg)
    sol = solve_ivp(lambda t, x: p.rhs(x, cfg.wob_n), (0, T), p.rest_state(), method="DOP853",
                    t_eval=r.t, rtol=1e-10, atol=1e-10)
    assert sol.success
    assert np.abs(sol.y[p.i_bit_w] - r.w_bit).max() < 2e-3
    # the top drive's first 0.2 s (the set-speed step, rate KP/Ir = 133 1/s) is the stiffest
    # transient: 2e-2 rad/s there, then the same 2e-3
    err_top = np.abs(sol.y[p.i_top_w] - r.w_top)
    assert err_top.max() < 2e-2
    assert err_top[r.t > 0.2].max() < 2e-3
