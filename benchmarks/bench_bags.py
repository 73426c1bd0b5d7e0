"""Bag read throughput [messages/s]: drill_twin's reader vs the mcap library alone, one run, same files.

    .venv/bin/python benchmarks/bench_bags.py [--minutes 10] [--rate-hz 50] [--repeat 5]

Writes a synthetic field log (three Float64 topics at ``--rate-hz`` for ``--minutes``,
like dmm/bit_speed, dmm/tob, dmm/wob) as a bare .mcap and as a rosbag2 bag, then times,
best of ``--repeat``:

* ``drill_twin read_float_series`` (bare .mcap and rosbag2 directory): all three topics
  decoded to numpy float64 arrays;
* ``mcap iter_decoded_messages``: the mcap library's reader with mcap_ros2's decoder,
  collecting ``msg.data`` and log times into numpy arrays (the same result);
* ``mcap iter_messages (no decode)``: the mcap library reading raw records only, a floor
  for any MCAP reader in Python;
* ``rosbags AnyReader + deserialize``: rosbags' reader on the rosbag2 directory.

Every reader's values are checked against the written ones before timing counts.
Ratios are relative to ``mcap iter_decoded_messages``.
"""

from __future__ import annotations

import argparse
import sys
import platform
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drill_twin.io import read_float_series, write_float_bag, write_float_mcap

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import best_of, cpu_description  # noqa: E402

TOPICS = ("dmm/bit_speed", "dmm/tob", "dmm/wob")


def _log(minutes: float, rate_hz: float, seed: int = 0) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * rate_hz)
    t = 1_700_000_000_000_000_000 + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    return {name: (t, rng.normal(size=n)) for name in TOPICS}


def _drill_twin(path: Path) -> dict[str, np.ndarray]:
    return {k: v.values for k, v in read_float_series(path, list(TOPICS)).items()}


def _mcap_decoded(path: Path) -> dict[str, np.ndarray]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    vals: dict[str, list[float]] = {}
    times: dict[str, list[int]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages():
            vals.setdefault(channel.topic, []).append(msg.data)
            times.setdefault(channel.topic, []).append(message.log_time)
    _ = {k: np.asarray(v, dtype=np.int64) for k, v in times.items()}
    return {k.lstrip("/"): np.asarray(v, dtype=np.float64) for k, v in vals.items()}


def _mcap_raw(path: Path) -> int:
    from mcap.reader import make_reader

    n = 0
    with open(path, "rb") as fh:
        for _ in make_reader(fh).iter_messages():
            n += 1
    return n


def _anyreader(path: Path) -> dict[str, np.ndarray]:
    from rosbags.highlevel import AnyReader

    vals: dict[str, list[float]] = {}
    with AnyReader([path]) as reader:
        for conn, _t, raw in reader.messages(connections=reader.connections):
            vals.setdefault(conn.topic.lstrip("/"), []).append(reader.deserialize(raw, conn.msgtype).data)
    return {k: np.asarray(v) for k, v in vals.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--repeat", type=int, default=5)
    ns = ap.parse_args()
    log = _log(ns.minutes, ns.rate_hz)
    n_msgs = sum(len(t) for t, _ in log.values())
    with tempfile.TemporaryDirectory(prefix="bench_bags_") as tmp:
        bare = write_float_mcap(Path(tmp) / "log.mcap", log, compression="none")
        bag = write_float_bag(Path(tmp) / "log_bag", log)
        cases: list[tuple[str, Callable[[], object], Path]] = [
            ("drill_twin read_float_series (.mcap)", lambda: _drill_twin(bare), bare),
            ("drill_twin read_float_series (rosbag2 dir)", lambda: _drill_twin(bag), bag),
            ("mcap iter_decoded_messages (.mcap)", lambda: _mcap_decoded(bare), bare),
            ("mcap iter_messages, no decode (.mcap)", lambda: _mcap_raw(bare), bare),
            ("rosbags AnyReader + deserialize (rosbag2 dir)", lambda: _anyreader(bag), bag),
        ]
        rows = []
        for name, fn, _path in cases:
            secs, out = best_of(fn, ns.repeat)
            if isinstance(out, dict):  # same values as written
                for topic, (_t, v) in log.items():
                    np.testing.assert_array_equal(out[topic], v)
            else:
                assert out == n_msgs, (name, out)
            rows.append((name, secs))
        size_mb = bare.stat().st_size / 1e6
    ref = dict(rows)["mcap iter_decoded_messages (.mcap)"]
    print(f"# cpu: {cpu_description()}")
    print(f"bench_bags: {n_msgs} Float64 messages ({ns.minutes:g} min x {len(TOPICS)} topics x {ns.rate_hz:g} Hz), "
          f".mcap {size_mb:.1f} MB, best of {ns.repeat}; python {platform.python_version()}, {platform.machine()}")
    print("| reader | time [s] | messages/s | vs mcap decoded |")
    print("|---|---:|---:|---:|")
    for name, secs in rows:
        print(f"| {name} | {secs:.3f} | {n_msgs / secs:,.0f} | {ref / secs:.1f}x |")


if __name__ == "__main__":
    main()
