"""The paper's map claims (model-notes section 8) on a coarse grid CI can afford.

Grid 40..120 rpm x 150..300 kN (3 x 4 points) at the paper's run length (150 s, severity
over the last 60 s, the deterministic end state as the stochastic start), 16
realizations per point (64 for the stiff map, see below): the claims are about which side of 0.8 a point falls and how
the stochastic statistics move, which this grid resolves with margins (measured with
these seeds: the closest P95-vs-deterministic case is 1.15 vs 1.06 at 120 rpm / 200 kN;
Table 4 pushes 3 SoftSpeed points over 0.8, at 0.85, 1.40 and 1.48, and the test asks
for 2; field points 1.12 > 0.9 and 0.002 / P95 0.09 < 0.7). Monte Carlo
statistics are judged within K standard errors: |difference| vs K * sqrt(s1^2 + s2^2) / sqrt(N).

Why 64 realizations for stiff: at 120 rpm / 200 kN the deterministic run sits on the
stick-slip limit cycle (SSS 1.06) but the point is bistable (model-notes section 5): about
3 in 4 stochastic realizations leave the cycle for the smooth rotation. The 95th
percentile lands in the stick-slip tail only when the sample resolves that tail; with 16
realizations it depends on whether 2 of them stay, with 64 the tail holds ~15 of them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_twin.config import TABLE3, TABLE4
from drill_twin.maps import MapResult, MapSpec, run_map

pytestmark = pytest.mark.slow

K = 4.0  # standard errors
N = 16
GRID = dict(rpm=(40.0, 80.0, 120.0), wob_kn=(150.0, 200.0, 250.0, 300.0))


def _map(tmp, name: str, **kw) -> MapResult:
    base = dict(realizations=N, percentile=95.0, duration_s=150.0, window_s=60.0, seed=2024, **GRID)
    base.update(kw)
    return run_map(MapSpec(**base), tmp / name, workers=2, progress=False)


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("faithful")
    return {
        "stiff3": _map(tmp, "stiff3", controller="stiff", stochastic=TABLE3, stochastic_label="table3",
                       realizations=4 * N),
        "soft3": _map(tmp, "soft3", controller="softspeed", stochastic=TABLE3, stochastic_label="table3"),
        "soft4": _map(tmp, "soft4", controller="softspeed", stochastic=TABLE4, stochastic_label="table4"),
        "field": _map(tmp, "field", controller="stiff", stochastic=TABLE3, stochastic_label="table3",
                      rpm=(120.0,), wob_kn=(191.0, 245.0), realizations=2 * N),
        "field_b": _map(tmp, "field_b", controller="stiff", stochastic=TABLE3, stochastic_label="table3",
                        rpm=(120.0,), wob_kn=(191.0, 245.0), realizations=2 * N, seed=7),
    }


def _severe(z: np.ndarray) -> set[tuple[int, int]]:
    return {tuple(ij) for ij in np.argwhere(z > 0.8)}


def test_no_blowups(maps):
    assert all(not m.blowups for m in maps.values())


def test_stiff_field_points(maps):
    """Claim 1: stick-slip at 120 rpm / 245 kN, none at 191 kN (deterministic)."""
    det = maps["field"].det[0]
    assert det[1] > 0.9 and det[0] < 0.7


def test_stochastic_percentile_at_or_above_deterministic_where_stick_slip(maps):
    """Claim 3: contours move right and down: P95 >= deterministic wherever SSS > 0.8."""
    checked = 0
    for name in ("stiff3", "soft3", "soft4", "field"):
        m = maps[name]
        pct = m.stats()["pct"]
        for i, j in _severe(m.det):
            assert pct[i, j] >= m.det[i, j], (name, m.rpm[i], m.wob_kn[j])
            checked += 1
    assert checked >= 10


def test_softspeed_severe_region_smaller_than_stiff(maps):
    """Claim 2: SoftSpeed's severe region is a strict subset of stiff's and its maximum lower."""
    stiff, soft = _severe(maps["stiff3"].det), _severe(maps["soft3"].det)
    assert soft < stiff and len(stiff) - len(soft) >= 3
    assert np.nanmax(maps["soft3"].det) < np.nanmax(maps["stiff3"].det)


def test_table3_keeps_the_08_line_table4_moves_it_for_softspeed(maps):
    """Claims 3-4: Table 3 leaves SoftSpeed's severe set unchanged; Table 4 enlarges it."""
    det = _severe(maps["soft3"].det)
    t3 = _severe(maps["soft3"].stats()["pct"])
    t4 = _severe(maps["soft4"].stats()["pct"])
    assert t3 == det
    assert t4 > det and len(t4 - det) >= 2
    assert _severe(maps["stiff3"].stats()["pct"]) == _severe(maps["stiff3"].det)  # stiff's stays put too


def test_larger_variance_larger_fluctuation_at_smooth_points(maps):
    """Table 4 (variance 0.0044 vs 0.0021): higher mean severity where the bit does not stick, by > K SE."""
    a, b = maps["soft3"], maps["soft4"]
    sa, sb = a.stats(), b.stats()
    smooth = np.argwhere(a.det < 0.1)
    assert len(smooth) >= 4
    for i, j in smooth:
        se = math.sqrt((sa["std"][i, j] ** 2 + sb["std"][i, j] ** 2) / N)
        assert sb["mean"][i, j] - sa["mean"][i, j] > K * se, (a.rpm[i], a.wob_kn[j])


def test_stochastic_191kN_fluctuates_instead_of_settling(maps):
    """Claim 5: at 120 rpm / 191 kN the deterministic bit speed settles; with the CP it keeps
    fluctuating (mean severity above the deterministic by > K SE) without stick-slip (P95 < 0.8)."""
    m = maps["field"]
    st = m.stats()
    n = 2 * N
    assert st["mean"][0, 0] - m.det[0, 0] > K * st["std"][0, 0] / math.sqrt(n)
    assert st["pct"][0, 0] < 0.7


def test_independent_seeds_agree_within_k_standard_errors(maps):
    """Two seeds at the smooth field point: means within K * sqrt(s1^2 + s2^2) / sqrt(N)."""
    a, b = maps["field"].stats(), maps["field_b"].stats()
    n = 2 * N
    se = math.sqrt((a["std"][0, 0] ** 2 + b["std"][0, 0] ** 2) / n)
    assert abs(a["mean"][0, 0] - b["mean"][0, 0]) < K * se
    assert a["mean"][0, 0] != b["mean"][0, 0]
