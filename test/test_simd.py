"""Each SIMD intrinsic of drill_twin.core.simd against numpy, lane by lane.

The extension uses numba internals (typed pointers, ``context.make_array``,
``cgutils.get_or_insert_function``); a numba or llvmlite upgrade that changes them must fail
here, one intrinsic at a time, before it changes the step. Inputs hold NaN, infinities, signed
zeros and subnormals; loads and stores run at offsets that are not multiples of LANES and must
touch exactly LANES elements (the step's partial last block is padded, never over-read).
Exact equality throughout: every reference is a correctly rounded IEEE operation.
"""

from __future__ import annotations

from fractions import Fraction

import numba
import numpy as np
import pytest

from drill_twin.core.simd import (LANES, bits, exp2i, fma, from_bits, lane, select_ge0, select_gt, splat,
                                  to_f64, uload, usplat, vabs, vfloor, vload, vload2, vmax, vmin, vsqrt,
                                  vstore, vstore2)

pytestmark = pytest.mark.numerics

SPECIAL = [np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, -2.2e-308, 1.0, -1.5, 3.75, 1e300, -7.0e-3, 2.5, -2.5,
           0.49999999999999994, 123456.789]


def _inputs(n_blocks: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = n_blocks * LANES
    a = rng.normal(0.0, 10.0, n)
    b = rng.normal(0.0, 10.0, n)
    c = rng.normal(0.0, 10.0, n)
    a[: len(SPECIAL)] = SPECIAL
    b[3: 3 + len(SPECIAL)] = SPECIAL[::-1]
    c[5: 5 + len(SPECIAL)] = SPECIAL
    return a, b, c


N_OPS = 17


@numba.njit(error_model="numpy")
def _float_ops(a, b, c, out):  # noqa: ANN001
    for i in range(0, a.size, LANES):
        x, y, z = vload(a, i), vload(b, i), vload(c, i)
        vstore(out[0], i, x + y)
        vstore(out[1], i, x - y)
        vstore(out[2], i, x * y)
        vstore(out[3], i, x / y)
        vstore(out[4], i, -x)
        vstore(out[5], i, fma(x, y, z))
        vstore(out[6], i, vabs(x))
        vstore(out[7], i, vmin(x, y))
        vstore(out[8], i, vmax(x, y))
        vstore(out[9], i, vfloor(x))
        vstore(out[10], i, select_ge0(x, y, z))
        vstore(out[11], i, select_gt(x, y, z, 2.0))
        vstore(out[12], i, vsqrt(x))
        vstore(out[13], i, 2.0 * x + 0.5)
        vstore(out[14], i, 1.0 / x - 3.0)
        vstore(out[15], i, splat(b[0]) + x * 0.0)
        for k in range(LANES):
            out[16, i + k] = lane(x, k)


def _fma_exact(x: float, y: float, z: float) -> float:
    if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
        return x * y + z
    return float(Fraction(x) * Fraction(y) + Fraction(z))


@pytest.fixture(scope="module")
def float_results():
    a, b, c = _inputs(5, 20261217)
    out = np.full((N_OPS, a.size), -12345.0)
    with np.errstate(all="ignore"):
        _float_ops(a, b, c, out)
    return a, b, c, out


def _same(got: np.ndarray, want: np.ndarray) -> None:
    # bit for bit, NaN equal to NaN, signed zeros told apart only where IEEE fixes the sign
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got[~np.isnan(want)]), np.signbit(want[~np.isnan(want)]))


@pytest.mark.parametrize("k,name,ref", [
    (0, "add", lambda a, b, c: a + b),
    (1, "sub", lambda a, b, c: a - b),
    (2, "mul", lambda a, b, c: a * b),
    (3, "div", lambda a, b, c: a / b),
    (4, "neg", lambda a, b, c: -a),
    (6, "vabs", lambda a, b, c: np.abs(a)),
    (9, "vfloor", lambda a, b, c: np.floor(a)),
    (10, "select_ge0", lambda a, b, c: np.where(a >= 0, b, c)),
    (11, "select_gt", lambda a, b, c: np.where(a > b, c, 2.0)),
    (12, "vsqrt", lambda a, b, c: np.sqrt(a)),
    (13, "float*vec+float", lambda a, b, c: 2.0 * a + 0.5),
    (14, "float/vec-float", lambda a, b, c: 1.0 / a - 3.0),
    (15, "splat", lambda a, b, c: b[0] + a * 0.0),
])
def test_float_intrinsic_matches_numpy(float_results, k, name, ref):
    a, b, c, out = float_results
    with np.errstate(all="ignore"):
        _same(out[k], ref(a, b, c))


def test_fma_is_rounded_once(float_results):
    a, b, c, out = float_results
    want = np.array([_fma_exact(x, y, z) for x, y, z in zip(a, b, c)])
    np.testing.assert_array_equal(out[5], want)
    # and it is not the twice-rounded a * b + c everywhere (the test can tell them apart)
    probe = np.full(LANES, 1.0 + 2.0 ** -30)
    got = np.empty((N_OPS, LANES))
    _float_ops(probe, probe, -(probe * probe), got)
    assert got[5, 0] == float(Fraction(probe[0]) ** 2 - Fraction(probe[0] * probe[0]))
    assert got[5, 0] != 0.0


def test_min_max_ignore_a_nan_like_fmin_fmax(float_results):
    a, b, c, out = float_results
    np.testing.assert_array_equal(out[7], np.fmin(a, b))
    np.testing.assert_array_equal(out[8], np.fmax(a, b))


def test_lane_reads_every_lane(float_results):
    a, out = float_results[0], float_results[3]
    _same(out[16], a)


@numba.njit
def _moves(src, dst, i, j):  # noqa: ANN001
    vstore(dst, j, vload(src, i))


@pytest.mark.parametrize("i,j", [(0, 0), (1, 3), (7, 9), (13, 2)])
def test_load_store_touch_exactly_lanes_elements_at_any_offset(i, j):
    src = np.arange(40, dtype=np.float64) + 0.25
    src[i + 2] = np.nan
    dst = np.full(40, -1.0)
    _moves(src, dst, i, j)
    want = np.full(40, -1.0)
    want[j: j + LANES] = src[i: i + LANES]
    np.testing.assert_array_equal(dst, want)


@numba.njit
def _moves2(src, dst, r, i, s, j):  # noqa: ANN001
    vstore2(dst, s, j, vload2(src, r, i) * 2.0)


def test_2d_load_store_address_row_and_column():
    src = np.arange(4 * 20, dtype=np.float64).reshape(4, 20)
    src[2, 5] = np.inf
    dst = np.zeros((3, 24))
    _moves2(src, dst, 2, 3, 1, 11)
    want = np.zeros((3, 24))
    want[1, 11: 11 + LANES] = src[2, 3: 3 + LANES] * 2.0
    np.testing.assert_array_equal(dst, want)


@numba.njit
def _int_ops(u, v, out):  # noqa: ANN001
    for i in range(0, u.size, LANES):
        x, y = uload(u, i), uload(v, i)
        vstore(out[0], i, from_bits(x + y))
        vstore(out[1], i, from_bits(x ^ y))
        vstore(out[2], i, from_bits(x & y))
        vstore(out[3], i, from_bits(x | y))
        vstore(out[4], i, from_bits(x * y))
        vstore(out[5], i, from_bits(x >> 13))
        vstore(out[6], i, from_bits(x << 7))
        vstore(out[7], i, from_bits(usplat(0xD2B74407B1CE6E93) + x))
        vstore(out[8], i, to_f64(x >> 11))
        vstore(out[9], i, from_bits(bits(vload(out[8], i)) & y))
        vstore(out[10], i, exp2i(vfloor(to_f64(x >> 54) - 512.0)))


def test_unsigned_lanes_wrap_like_uint64():
    rng = np.random.default_rng(7)
    u = rng.integers(0, 2 ** 63, 3 * LANES, dtype=np.int64).view(np.uint64) * np.uint64(2) + np.uint64(1)
    v = rng.integers(0, 2 ** 63, 3 * LANES, dtype=np.int64).view(np.uint64)
    u[0], v[0] = np.uint64(2 ** 64 - 1), np.uint64(2 ** 64 - 1)
    out = np.zeros((11, u.size))
    _int_ops(u, v, out)
    o = out.view(np.uint64)
    with np.errstate(over="ignore"):
        np.testing.assert_array_equal(o[0], u + v)
        np.testing.assert_array_equal(o[1], u ^ v)
        np.testing.assert_array_equal(o[2], u & v)
        np.testing.assert_array_equal(o[3], u | v)
        np.testing.assert_array_equal(o[4], u * v)
        np.testing.assert_array_equal(o[5], u >> np.uint64(13))
        np.testing.assert_array_equal(o[6], u << np.uint64(7))
        np.testing.assert_array_equal(o[7], u + np.uint64(0xD2B74407B1CE6E93))
    np.testing.assert_array_equal(out[8], (u >> np.uint64(11)).astype(np.float64))
    np.testing.assert_array_equal(o[9], out[8].view(np.uint64) & v)
    n = np.floor((u >> np.uint64(54)).astype(np.float64) - 512.0)
    np.testing.assert_array_equal(out[10], np.ldexp(1.0, n.astype(int)))
