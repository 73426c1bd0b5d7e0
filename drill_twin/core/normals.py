"""Counter-based standard normals: stream (seed, g, r), normal j, computed anywhere, in any order.

Normals 2b and 2b + 1 of the stream (seed, grid point g, realization r) are a function of those
four integers alone: Philox-4x32-10 (Salmon et al., SC'11; the Random123 reference: counter
(b mod 2^32, b div 2^32, r, g), key (seed mod 2^32, seed div 2^32)) gives four 32-bit words, the
first two make a uniform u1 in (0, 1), the last two a uniform u2 in [0, 1), and Box-Muller takes
z = sqrt(-2 ln u1) (cos, sin)(2 pi u2). No state is carried between pairs, so the compiled step draws
them in its own loop (:func:`fill_lanes`, LANES realizations at once), and serial, parallel,
Dask and resumed runs give the same numbers byte for byte: a realization's j-th normal does not
depend on which process, block, lane or chunk computes it.

:class:`NormalStream` is the Python handle (what :func:`~drill_twin.core.batch.realization_rng`
returns and what :class:`~drill_twin.core.plant.SteppedTwin` draws from): a position in one stream,
with numpy's ``standard_normal`` call shape. The log and cosine are polynomials on the lanes
(:mod:`.simd`), no libm: every path gets the same bits.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from .jit import njit
from numpy.typing import NDArray

from .simd import (LANES, bits, fma, from_bits, select_gt, splat, to_f64, uload, usplat, vfloor, vload, vsqrt,
                   vstore)

__all__ = ["NormalStream", "stream_for", "fill_lanes", "normal_pairs", "philox4x32", "stream_normals",
           "STREAM_DESCRIPTION"]

STREAM_DESCRIPTION = ("drill_twin counter-based normals: Philox-4x32-10, counter (b mod 2^32, b div 2^32, r, g), "
                      "key (seed mod 2^32, seed div 2^32) -> Box-Muller sqrt(-2 ln u1) (cos, sin)(2 pi u2) = "
                      "normals 2b, 2b+1 of realization r at grid point g")

L = LANES
_M0, _M1 = 0xD2511F53, 0xCD9E8D57
_W0, _W1 = 0x9E3779B9, 0xBB67AE85
_MASK = 0xFFFFFFFF
_LN2 = 6.93147180559945286227e-01
_TWO_PI = 6.28318530717958647692
_2M53 = 1.0 / 9007199254740992.0


@njit(cache=True, inline="always", error_model="numpy")
def _philox(c0, c1, c2, c3, k0, k1):
    """Philox-4x32-10 on lanes of 32-bit words held in 64-bit lanes (Random123's round and key schedule)."""
    for i in range(10):
        if i > 0:
            k0 = (k0 + _W0) & _MASK
            k1 = (k1 + _W1) & _MASK
        p0 = c0 * _M0
        p1 = c2 * _M1
        c0, c1, c2, c3 = ((p1 >> 32) ^ c1 ^ k0), (p1 & _MASK), ((p0 >> 32) ^ c3 ^ k1), (p0 & _MASK)
    return c0, c1, c2, c3


@njit(cache=True, inline="always", error_model="numpy")
def _log01(u):
    """ln u for u in (0, 1]: u = 2^e m, m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh(f / (2 + f)), f = m - 1."""
    b = bits(u)
    e = to_f64(b >> 52) - 1023.0
    m = from_bits((b & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000)
    big = select_gt(m, 1.4142135623730951, splat(1.0), splat(0.0))
    m = m * select_gt(m, 1.4142135623730951, splat(0.5), splat(1.0))
    e = e + big
    f = m - 1.0
    s = f / (2.0 + f)
    s2 = s * s
    p = fma(s2, 1 / 23, 1 / 21)
    p = fma(s2, p, 1 / 19)
    p = fma(s2, p, 1 / 17)
    p = fma(s2, p, 1 / 15)
    p = fma(s2, p, 1 / 13)
    p = fma(s2, p, 1 / 11)
    p = fma(s2, p, 1 / 9)
    p = fma(s2, p, 1 / 7)
    p = fma(s2, p, 1 / 5)
    p = fma(s2, p, 1 / 3)
    return fma(e, _LN2, 2.0 * s * fma(s2, p, 1.0))


@njit(cache=True, inline="always", error_model="numpy")
def _sincos2pi(u):
    """(cos 2 pi u, sin 2 pi u) for u in [0, 1): quadrant q = round(4 u), a = u - q/4 in [-1/8, 1/8] (exact)."""
    q = vfloor(fma(u, 4.0, 0.5))
    a = u - 0.25 * q
    t = _TWO_PI * a
    t2 = t * t
    c = fma(t2, 1 / 6402373705728000, -1 / 20922789888000)
    c = fma(t2, c, 1 / 87178291200)
    c = fma(t2, c, -1 / 479001600)
    c = fma(t2, c, 1 / 3628800)
    c = fma(t2, c, -1 / 40320)
    c = fma(t2, c, 1 / 720)
    c = fma(t2, c, -1 / 24)
    c = fma(t2, c, 0.5)
    c = fma(-t2, c, 1.0)
    s = fma(t2, -1 / 121645100408832000, 1 / 355687428096000)
    s = fma(t2, s, -1 / 1307674368000)
    s = fma(t2, s, 1 / 6227020800)
    s = fma(t2, s, -1 / 39916800)
    s = fma(t2, s, 1 / 362880)
    s = fma(t2, s, -1 / 5040)
    s = fma(t2, s, 1 / 120)
    s = fma(t2, s, -1 / 6)
    s = fma(t * t2, s, t)
    qm = q - 4.0 * vfloor(0.25 * q)  # 0, 1, 2, 3 (q = 4 is quadrant 0)
    # (cos, sin)(a + q pi/2): q = 0: (c, s), 1: (-s, c), 2: (-c, -s), 3: (s, -c)
    cq = select_gt(0.5, qm, c, select_gt(1.5, qm, -s, select_gt(2.5, qm, -c, s)))
    sq = select_gt(0.5, qm, s, select_gt(1.5, qm, c, select_gt(2.5, qm, -s, -c)))
    return cq, sq


@njit(cache=True, inline="always", error_model="numpy")
def normal_pairs(k0, k1, g, r, b):
    """Normals 2b and 2b + 1 of stream (seed, g, r) in every lane (UVEC key words k0, k1, g, r, pair b)."""
    o0, o1, o2, o3 = _philox(b & _MASK, b >> 32, r & _MASK, g & _MASK, k0 & _MASK, k1 & _MASK)
    u1 = fma(to_f64((o0 << 21) ^ (o1 >> 11)), _2M53, 0.5 * _2M53)  # (0, 1)
    u2 = to_f64((o2 << 21) ^ (o3 >> 11)) * _2M53  # [0, 1)
    rad = vsqrt(-2.0 * _log01(u1))
    c, s = _sincos2pi(u2)
    return rad * c, rad * s


@njit(cache=True, inline="always", error_model="numpy")
def fill_lanes(k0, k1, g, r, pos, n, scale, seq, out):
    """out[k L + lane] = scale * normal pos + k of each lane's stream, k < n (seq: scratch of (2 (n // 2) + 2) L).

    Pairs from pos // 2 on fill seq with normals 2 b, 2 b + 1, ...; a lane at an odd position reads one on.
    """
    b = pos >> 1
    odd = to_f64(pos & 1)
    for m in range(n // 2 + 1):
        zc, zs = normal_pairs(k0, k1, g, r, b + m)
        vstore(seq, 2 * m * L, zc)
        vstore(seq, (2 * m + 1) * L, zs)
    for k in range(n):
        vstore(out, k * L, scale * select_gt(odd, 0.5, vload(seq, (k + 1) * L), vload(seq, k * L)))


@njit(cache=True, error_model="numpy")
def philox4x32(ctr, key):
    """Philox-4x32-10 of one counter (4 words) and key (2 words), for the known-answer test."""
    c = np.zeros(4 * L, dtype=np.uint64)
    k = np.zeros(2 * L, dtype=np.uint64)
    for r in range(L):
        for i in range(4):
            c[i * L + r] = ctr[i]
        for i in range(2):
            k[i * L + r] = key[i]
    o = _philox(uload(c, 0), uload(c, L), uload(c, 2 * L), uload(c, 3 * L), uload(k, 0), uload(k, L))
    out = np.zeros(4 * L, dtype=np.float64)
    for i in range(4):
        vstore(out, i * L, to_f64(o[i]))
    res = np.zeros(4, dtype=np.uint64)
    for i in range(4):
        res[i] = np.uint64(out[i * L])
    return res


@njit(cache=True, error_model="numpy")
def _fill(seed, g, r, j0, out):
    """out[i] = normal j0 + i of stream (seed, g, r): lane l takes positions j0 + l per, ..., j0 + (l + 1) per - 1."""
    n = out.size
    per = (n + L - 1) // L
    pos = np.empty(L, dtype=np.uint64)
    for i in range(L):
        pos[i] = j0 + np.uint64(i * per)
    seq = np.empty((2 * (per // 2) + 2) * L)
    buf = np.empty(per * L)
    fill_lanes(usplat(seed & _MASK), usplat(seed >> 32), usplat(g), usplat(r), uload(pos, 0), per, 1.0, seq, buf)
    for i in range(L):
        for k in range(per):
            if i * per + k < n:
                out[i * per + k] = buf[k * L + i]


def _check_word(name: str, v: int, bits_: int) -> int:
    v = int(v)
    if not 0 <= v < 2 ** bits_:
        raise ValueError(f"{name} must be an integer in [0, 2^{bits_}), got {v}")
    return v


def stream_normals(seed: int, g: int, r: int, start: int, n: int) -> NDArray[np.float64]:
    """Normals start .. start + n - 1 of stream (seed, g, r)."""
    out = np.empty(int(n))
    _fill(np.uint64(_check_word("seed", seed, 64)), np.uint64(_check_word("grid index", g, 32)),
          np.uint64(_check_word("realization", r, 32)), np.uint64(_check_word("position", start, 64)), out)
    return out


class NormalStream:
    """A position in the counter-based normal stream (seed, g, r) (see the module doc).

    ``standard_normal()`` / ``standard_normal(n)`` / ``standard_normal(out=a)`` draw the next
    normals like numpy's ``Generator`` does; ``position`` is how many have been drawn. The
    compiled step draws from the same stream itself, given (seed, g, r, position).
    """

    __slots__ = ("seed", "g", "r", "position")

    def __init__(self, seed: int, g: int = 0, r: int = 0, position: int = 0) -> None:
        self.seed = _check_word("seed", seed, 64)
        self.g = _check_word("grid index", g, 32)
        self.r = _check_word("realization", r, 32)
        self.position = _check_word("position", position, 64)

    def __repr__(self) -> str:
        return f"NormalStream(seed={self.seed}, g={self.g}, r={self.r}, position={self.position})"

    def standard_normal(self, size: int | tuple[int, ...] | None = None, out: NDArray[np.float64] | None = None):
        if out is not None:
            flat = stream_normals(self.seed, self.g, self.r, self.position, out.size)
            out[...] = flat.reshape(out.shape)
            self.position += out.size
            return out
        n = 1 if size is None else int(np.prod(size))
        z = stream_normals(self.seed, self.g, self.r, self.position, n)
        self.position += n
        if size is None:
            return float(z[0])
        return z.reshape(size)

    def words(self) -> tuple[int, int, int, int]:
        """(seed, g, r, position): what the compiled step needs to draw on from here."""
        return self.seed, self.g, self.r, self.position



def stream_for(seed: int | Sequence[int]) -> NormalStream:
    """The stream of ``seed``: an integer (g = r = 0) or a sequence (seed[, g[, r]])."""
    if isinstance(seed, (int, np.integer)):
        return NormalStream(int(seed))
    words = [int(v) for v in seed]
    if not 1 <= len(words) <= 3:
        raise ValueError(f"a seed sequence is (seed[, grid index[, realization]]), got {list(seed)!r}")
    return NormalStream(*words)
