"""Fuzz the bag reader: truncations and byte flips of small valid MCAP files.

The only acceptable outcomes are a result or a :class:`BagError`; anything else (a
third-party exception, a traceback) fails. Bounded: a fixed number of examples, derandomized
(hypothesis' database off), so the run is reproducible and its time bounded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drill_twin.errors import BagError
from drill_twin.io import bag_info, read_float_series, write_float_bag, write_float_mcap

FUZZ = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _seed_files(tmp: Path) -> dict[str, bytes]:
    t = 1_000_000_000 + np.arange(60, dtype=np.int64) * 20_000_000
    s = {"dmm/bit_speed": (t, np.linspace(0.0, 12.0, 60)), "dmm/tob": (t, np.linspace(-1.0, 1.0, 60))}
    plain = write_float_mcap(tmp / "plain.mcap", s, chunk_size=512)
    zstd = write_float_mcap(tmp / "zstd.mcap", s, compression="zstd", chunk_size=512)
    rb2 = write_float_bag(tmp / "rb2", s)  # rosbags' own MCAP writer
    return {"plain": plain.read_bytes(), "zstd": zstd.read_bytes(), "rosbags": (rb2 / "rb2.mcap").read_bytes()}


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    return _seed_files(tmp_path_factory.mktemp("seeds"))


def _try_all(path: Path) -> None:
    for call in (lambda: read_float_series(path, ["dmm/bit_speed"]), lambda: read_float_series(path),
                 lambda: bag_info(path)):
        try:
            out = call()
        except BagError as err:
            assert str(err) and "\n" not in str(err)
            continue
        assert out is not None


@pytest.mark.slow
@FUZZ
@given(which=st.sampled_from(["plain", "zstd", "rosbags"]), data=st.data())
def test_fuzz_truncate_and_flip(tmp_path: Path, seeds: dict[str, bytes], which: str, data: st.DataObject) -> None:
    raw = bytearray(seeds[which])
    cut = data.draw(st.integers(min_value=0, max_value=len(raw)), label="keep")
    raw = raw[:cut]
    flips = data.draw(st.lists(st.tuples(st.integers(0, max(len(raw) - 1, 0)), st.integers(1, 255)), max_size=4),
                      label="flips")
    for pos, xor in flips:
        if raw:
            raw[pos] ^= xor
    f = tmp_path / f"f_{which}.mcap"
    f.write_bytes(bytes(raw))
    _try_all(f)
    # the same bytes as a killed rosbag2 recording (directory without metadata.yaml)
    d = tmp_path / f"d_{which}"
    d.mkdir(exist_ok=True)
    (d / "d_0.mcap").write_bytes(bytes(raw))
    _try_all(d)
    f.unlink()


@FUZZ
@given(junk=st.binary(max_size=200))
def test_fuzz_garbage_after_magic(tmp_path: Path, junk: bytes) -> None:
    f = tmp_path / "g.mcap"
    f.write_bytes(b"\x89MCAP0\r\n" + junk)
    _try_all(f)


@pytest.fixture(scope="module")
def other_seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    from drill_twin.io import write_float_bag1

    tmp = tmp_path_factory.mktemp("other")
    t = 1_000_000_000 + np.arange(40, dtype=np.int64) * 20_000_000
    s = {"dmm/bit_speed": (t, np.linspace(0.0, 12.0, 40))}
    bag = write_float_bag(tmp / "mc", s)
    return {"ros1": write_float_bag1(tmp / "x.bag", s).read_bytes(),
            "metadata": (bag / "metadata.yaml").read_bytes(), "mcap": (bag / "mc.mcap").read_bytes()}


@settings(max_examples=100, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(which=st.sampled_from(["ros1", "metadata"]), data=st.data())
def test_fuzz_ros1_and_metadata_yaml(tmp_path: Path, other_seeds: dict[str, bytes], which: str,
                                     data: st.DataObject) -> None:
    raw = bytearray(other_seeds[which])
    raw = raw[: data.draw(st.integers(0, len(raw)), label="keep")]
    for pos, xor in data.draw(st.lists(st.tuples(st.integers(0, max(len(raw) - 1, 0)), st.integers(1, 255)),
                                       max_size=4), label="flips"):
        if raw:
            raw[pos] ^= xor
    if which == "ros1":
        f = tmp_path / "x.bag"
        f.write_bytes(bytes(raw))
        _try_all(f)
    else:  # a damaged metadata.yaml next to a good .mcap
        d = tmp_path / "mc"
        d.mkdir(exist_ok=True)
        (d / "mc.mcap").write_bytes(other_seeds["mcap"])
        (d / "metadata.yaml").write_bytes(bytes(raw))
        _try_all(d)
