"""Drill-string assembly (Table 1, Eq. 2-4) and its modal properties."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from drill_twin.config import load_string_config
from drill_twin.core.string import build_model, modal_analysis

G, RHO = 85.3e9, 7850.0


def _j(do: float, di: float) -> float:
    return math.pi / 32 * (do**4 - di**4)


def test_element_inertias_and_stiffnesses_from_table1():
    m = build_model(load_string_config())
    lp = 4733.6 / 15
    jp, jh, jc, jb = _j(0.140, 0.119), _j(0.140, 0.076), _j(0.171, 0.071), _j(0.216, 0.057)
    assert m.n == 18
    np.testing.assert_allclose(m.inertia[1:16], RHO * lp * jp, rtol=1e-12)
    assert m.inertia[0] == 900.0
    assert m.inertia[16] == pytest.approx(RHO * 171.30 * jh, rel=1e-12)
    assert m.inertia[17] == pytest.approx(RHO * 294.90 * jc + RHO * 0.25 * jb, rel=1e-12)
    np.testing.assert_allclose(m.stiffness[:15], G * jp / lp, rtol=1e-12)
    assert m.stiffness[15] == pytest.approx(G * jh / 171.30, rel=1e-12)
    assert m.stiffness[16] == pytest.approx(G * jc / 294.90, rel=1e-12)
    # hand figures: pipe element ~44.66 kg m^2 and ~4873 N m/rad
    assert m.inertia[1] == pytest.approx(44.66, abs=0.01)
    assert m.stiffness[0] == pytest.approx(4873, abs=1)


def test_matrices_structure():
    m = build_model(load_string_config())
    K, C = m.K, m.C
    np.testing.assert_allclose(K, K.T)
    np.testing.assert_allclose(K @ np.ones(m.n), 0.0, atol=1e-6)  # rigid rotation stores no energy
    assert np.count_nonzero(np.triu(K, 2)) == 0  # tridiagonal chain
    np.testing.assert_allclose(C, 0.25 * m.M + 0.01 * K)
    assert np.all(np.linalg.eigvalsh(K) > -1e-6)


@pytest.mark.parametrize("n", [5, 15, 40])
def test_element_count_is_a_parameter(n):
    m = build_model(load_string_config(n_pipe_elements=n))
    assert m.n == n + 3
    assert m.element_inertia[:n].sum() == pytest.approx(RHO * 4733.6 * _j(0.140, 0.119), rel=1e-12)


def _continuum_first_mode(top_fixed: bool, ir: float = 900.0) -> float:
    """First torsional natural frequency of the stepped continuous shaft (transfer matrices).

    State (theta, T) along the string; each uniform section of length L with k = w/c:
    theta' = cos(kL) theta + sin(kL)/(G J k) T, T' = -G J k sin(kL) theta + cos(kL) T.
    Top: theta = 0 (fixed) or T = -Ir w^2 theta (top inertia); bottom: bit inertia.
    """
    c = math.sqrt(G / RHO)
    secs = [(_j(0.140, 0.119), 4733.6), (_j(0.140, 0.076), 171.30), (_j(0.171, 0.071), 294.90)]
    ib = RHO * 0.25 * _j(0.216, 0.057)

    def residual(w: float) -> float:
        k = w / c
        th, T = (0.0, 1.0) if top_fixed else (1.0, -ir * w * w)
        for J, L in secs:
            cs, sn = math.cos(k * L), math.sin(k * L)
            th, T = cs * th + sn / (G * J * k) * T, -G * J * k * sn * th + cs * T
        return T - ib * w * w * th  # free end carrying the bit inertia: T(L) = Ib w^2 theta

    ws = np.linspace(0.05, 1.6, 2000)
    r = [residual(w) for w in ws]
    i = next(i for i in range(len(r) - 1) if np.sign(r[i]) != np.sign(r[i + 1]))
    return brentq(residual, ws[i], ws[i + 1])


@pytest.mark.parametrize("lumping", ["node", "half"])
@pytest.mark.parametrize("top_fixed", [True, False])
def test_first_mode_converges_to_continuum_eigen_analysis(lumping, top_fixed):
    exact = _continuum_first_mode(top_fixed)
    cfg = replace(load_string_config(), lumping=lumping)
    coarse = modal_analysis(build_model(cfg), top_fixed=top_fixed)[0][0]
    fine = modal_analysis(build_model(cfg.with_pipe_elements(400)), top_fixed=top_fixed)[0][0]
    assert abs(fine - exact) / exact < 2e-3
    # 15 elements: within 3 % of the continuum (the paper's node lumping errs low)
    assert abs(coarse - exact) / exact < 0.03
    assert abs(fine - exact) <= abs(coarse - exact) + 1e-9


def test_reference_modal_figures():
    """model-notes' figures (0.819 / 2.60 / 4.55 top fixed, 1.06 / 2.71 / 4.61 free, ~27 highest)
    are those of half lumping; the paper's node lumping (Eq. 2, the default) gives 0.80 top fixed."""
    half = build_model(replace(load_string_config(), lumping="half"))
    wf = modal_analysis(half, top_fixed=True)[0]
    np.testing.assert_allclose(wf[:3], [0.819, 2.60, 4.55], rtol=5e-3)
    w, _ = modal_analysis(half)
    np.testing.assert_allclose(w[:3], [1.06, 2.71, 4.61], rtol=5e-3)
    assert w[-1] == pytest.approx(27, rel=0.02)
    node = build_model(load_string_config())
    assert modal_analysis(node, top_fixed=True)[0][0] == pytest.approx(0.8005, abs=5e-4)


@pytest.mark.parametrize("lumping", ["node", "half"])
def test_first_mode_damping_near_12_percent(lumping):
    m = build_model(replace(load_string_config(), lumping=lumping))
    w, zeta = modal_analysis(m)
    assert 0.11 < zeta[0] < 0.13
    assert zeta[0] == pytest.approx(0.5 * (0.25 / w[0] + 0.01 * w[0]))
    # cross-check against the damped complex eigenvalues of the first-order system
    lam = np.linalg.eigvals(m.A)
    osc = lam[np.abs(lam.imag) > 1e-6]
    first = osc[np.argmin(np.abs(osc))]
    assert -first.real / abs(first) == pytest.approx(zeta[0], rel=1e-6)
