"""The counter-based normal streams (drill_twin.core.normals) the step draws from.

Philox-4x32-10 is checked against the known answers published with its reference
implementation (Random123, tests/kat_vectors), the normals against the standard normal law, and
the stream against itself: normal j depends on (seed, g, r, j) only, whoever draws it, in
whatever pieces, lane or block.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from drill_twin.config import TABLE3, load_twin_config
from drill_twin.core.batch import deterministic_run, realization_rng, run_batch
from drill_twin.core.normals import NormalStream, philox4x32, stream_for, stream_normals

# Random123 (github.com/DEShawResearch/random123) tests/kat_vectors, the three "philox4x32 10" lines:
# counter (4 words), key (2 words), expected output (4 words).
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


@pytest.mark.parametrize("ctr,key,expected", KAT)
def test_philox_matches_the_reference_known_answers(ctr, key, expected):
    got = philox4x32(np.array(ctr, dtype=np.uint64), np.array(key, dtype=np.uint64))
    assert [int(v) for v in got] == list(expected)


def test_normals_follow_the_standard_normal_law():
    z = stream_normals(20261217, 4, 9, 0, 1 << 20)
    n = z.size
    assert abs(z.mean()) < 5 / np.sqrt(n)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2 / n)
    assert abs(stats.skew(z)) < 5 * np.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < 5 * np.sqrt(24 / n)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # tails: P(|z| > 4) = 6.3e-5 -> ~66 of 2^20; Box-Muller's radius reaches beyond 5
    assert 30 < np.sum(np.abs(z) > 4.0) < 110 and np.abs(z).max() > 4.5
    # no correlation between neighbours, nor between the cos and sin halves of a pair
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 5 / np.sqrt(n)
    assert abs(np.corrcoef(z[0::2], z[1::2])[0, 1]) < 5 / np.sqrt(n / 2)


def test_streams_of_other_realizations_points_and_seeds_are_uncorrelated():
    n = 1 << 18
    base = stream_normals(1, 0, 0, 0, n)
    for other in (stream_normals(1, 0, 1, 0, n), stream_normals(1, 1, 0, 0, n), stream_normals(2, 0, 0, 0, n)):
        assert not np.array_equal(base, other)
        assert abs(np.corrcoef(base, other)[0, 1]) < 5 / np.sqrt(n)


@pytest.mark.parametrize("start", [0, 1, 2, 7, 2 ** 32 - 1, 2 ** 33 + 5])
def test_normal_j_depends_on_j_alone_not_on_the_pieces(start):
    whole = stream_normals(5, 2, 3, start, 101)
    parts = np.concatenate([stream_normals(5, 2, 3, start + a, b - a) for a, b in ((0, 1), (1, 2), (2, 37), (37, 101))])
    np.testing.assert_array_equal(whole, parts)
    s = NormalStream(5, 2, 3, position=start)
    drawn = np.concatenate([[s.standard_normal()], s.standard_normal(10), s.standard_normal(out=np.empty(90))])
    np.testing.assert_array_equal(whole, drawn)
    assert s.position == start + 101


def test_seeds_name_the_stream_and_bad_words_are_refused():
    assert stream_for(7).words() == (7, 0, 0, 0)
    assert stream_for([7, 3, 2]).words() == (7, 3, 2, 0)
    assert realization_rng(7, 3, 2).words() == (7, 3, 2, 0)
    for bad in (-1, 2 ** 64):
        with pytest.raises(ValueError, match="seed must be an integer"):
            NormalStream(bad)
    with pytest.raises(ValueError, match="realization must be an integer"):
        NormalStream(1, 0, 2 ** 32)
    with pytest.raises(ValueError, match="seed sequence"):
        stream_for([1, 2, 3, 4])


class _Handed:
    """A generator that is not a NormalStream (so run() draws its normals and hands them to the step)."""

    def __init__(self, stream: NormalStream) -> None:
        self.s = stream

    def standard_normal(self, size=None, out=None):  # noqa: ANN001
        return self.s.standard_normal(size, out=out)


@pytest.mark.parametrize("continuous", [False, True])
def test_the_step_draws_the_same_normals_as_the_stream(continuous):
    """In-step draws (lanes, blocks, chunks) == the stream drawn in Python and handed to the step, bit for bit."""
    cfg = load_twin_config(overrides={"wob_kn": 245.0}, continuous=continuous)
    x0 = deterministic_run(cfg, 3.0).x_final[:, 0]
    s = replace(cfg, stochastic=TABLE3)
    R = 11  # a full block of 8 and a padded one
    a = run_batch(s, 1.7, x0, [realization_rng(3, 5, r) for r in range(R)], window_s=1.0, time_chunk_s=0.3)
    b = run_batch(s, 1.7, x0, [_Handed(realization_rng(3, 5, r)) for r in range(R)], window_s=1.0)
    np.testing.assert_array_equal(a.severity, b.severity)
    np.testing.assert_array_equal(a.x_final, b.x_final)
    # and the positions are handed back: drawing on continues the stream
    g = realization_rng(3, 5, 0)
    run_batch(s, 1.7, x0, [g], window_s=1.0)
    assert g.position == 1 + round(1.7 / s.dt_s)

