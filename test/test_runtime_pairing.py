"""runtime.pairing: each top_drive/speed with its period's top_drive/torque, decided from order alone.

The two topics arrive apart: on a loaded machine one ran hundreds of samples ahead of the other
(a bag of ``up --estimator`` held 2794 periods for the plant's 2600 when a count bounded the wait).
"""

from __future__ import annotations

import random

import pytest

from drill_twin.runtime.pairing import STALL_S, Sample, SurfacePairer


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _plant(n: int, t0_ns: int = 1_000_000) -> tuple[list[tuple[str, int, float]], list[tuple[str, int, float]]]:
    """The plant's messages for periods 1..n: sample 0's speed, then each period's torque just before
    its speed (source timestamps in publication order). Returns (torques, speeds) as (topic, ns, value)."""
    torques, speeds = [], [("s", t0_ns, 12.0)]
    ns = t0_ns
    for k in range(1, n + 1):
        ns += 10_000
        torques.append(("t", ns, 1000.0 + k))
        ns += 10
        speeds.append(("s", ns, 12.0 + k * 1e-3))
    return torques, speeds


def _feed(p: SurfacePairer, msgs) -> list[Sample]:  # noqa: ANN001
    out: list[Sample] = []
    for topic, ns, v in msgs:
        out += p.torque(ns, v) if topic == "t" else p.speed(ns, v)
    return out


def _expected(n: int) -> list[Sample]:
    return [Sample(1000.0 + k, 12.0 + k * 1e-3) for k in range(1, n + 1)]


def test_interleaved_topics_pair_each_period():
    torques, speeds = _plant(50)
    msgs = [speeds[0]] + [m for pair in zip(torques, speeds[1:]) for m in pair]
    p = SurfacePairer(FakeClock())
    assert _feed(p, msgs) == _expected(50)
    assert p.ignored_speeds == 1 and p.waiting == (0, 0)  # sample 0: a start-up sample


@pytest.mark.parametrize("first", ["torques", "speeds"])
def test_one_topic_hundreds_of_samples_ahead_loses_nothing(first):
    """A whole run of one topic before any of the other: every period still paired (no forecasts)."""
    torques, speeds = _plant(600)
    msgs = torques + speeds if first == "torques" else speeds + torques
    p = SurfacePairer(FakeClock())
    got = _feed(p, msgs)
    assert got == _expected(600), (len(got), sum(s.speed_rad_s is None for s in got))
    assert p.stalled == 0
    # sample 0 (no torque before it) is a start-up sample, not a period
    assert p.ignored_speeds == 1


def test_a_lost_speed_and_a_lost_torque_are_forecasts_from_order():
    torques, speeds = _plant(6)
    del speeds[3]  # period 3's speed lost: its torque is forecast alone once period 4's speed comes
    del torques[4]  # period 5's torque lost: its speed is forecast with the last torque (period 4's)
    msgs = [speeds[0]] + [m for pair in zip(torques, speeds[1:]) for m in pair]
    msgs = sorted(msgs, key=lambda m: m[1])  # publication order
    got = _feed(SurfacePairer(FakeClock()), msgs)
    assert got == [Sample(1001.0, 12.001), Sample(1002.0, 12.002), Sample(1003.0, None), Sample(1004.0, 12.004),
                   Sample(1004.0, None), Sample(1006.0, 12.006)]


def test_sample_zero_re_sent_is_not_a_period():
    torques, speeds = _plant(3)
    p = SurfacePairer(FakeClock())
    s0 = speeds[0]
    got = _feed(p, [s0, ("s", s0[1] + 1, s0[2]), ("s", s0[1] + 2, s0[2]), torques[0], speeds[1],
                    ("s", speeds[1][1] + 5, speeds[1][2]),  # a re-send after pairing: bit for bit the last speed
                    torques[1], speeds[2], torques[2], speeds[3]])
    assert got == _expected(3)
    assert p.ignored_speeds == 4


def test_rejected_values_keep_their_period():
    torques, speeds = _plant(3)
    torques[1] = ("t", torques[1][1], None)  # a rejected torque: forecast with the last torque
    speeds[3] = ("s", speeds[3][1], None)  # a rejected speed: forecast with its torque
    msgs = sorted([speeds[0], *torques, *speeds[1:]], key=lambda m: m[1])
    assert _feed(SurfacePairer(FakeClock()), msgs) == [Sample(1001.0, 12.001), Sample(1001.0, None),
                                                      Sample(1003.0, None)]


def test_a_silent_speed_topic_gives_forecasts_after_stall_s():
    """Only a topic that stops altogether (seconds of wall time) has its other half taken as lost."""
    clock = FakeClock()
    torques, speeds = _plant(20)
    p = SurfacePairer(clock)
    got = _feed(p, [speeds[0], torques[0], speeds[1]])
    assert got == _expected(1)
    for k, m in enumerate(torques[1:], start=2):  # the speeds stop; torques every 0.5 s of wall
        clock.t += 0.5
        got += _feed(p, [m])
        # a torque waits until the speeds have been silent STALL_S and it has waited that long
        waited = [t for t in range(2, k + 1) if (k - t) * 0.5 >= STALL_S]
        assert len(got) == 1 + len(waited), (k, len(got))
    assert got[1:] == [Sample(1000.0 + k, None) for k in range(2, 2 + len(got) - 1)]
    assert p.stalled == len(got) - 1 and p.waiting[0] == 20 - len(got)


@pytest.mark.parametrize("seed", range(10))
def test_random_skews_without_losses_pair_every_period(seed):
    """Seeded: each topic in order, arrival skews of up to 800 samples either way: every period exact."""
    rng = random.Random(seed)
    n = 400
    torques, speeds = _plant(n)
    msgs, i, j = [], 0, 0
    while i < len(torques) or j < len(speeds):
        if j >= len(speeds) or (i < len(torques) and rng.random() < 0.5 and i - j < rng.randint(-800, 800)):
            msgs.append(torques[i])
            i += 1
        else:
            msgs.append(speeds[j])
            j += 1
    p = SurfacePairer(FakeClock())
    assert _feed(p, msgs) == _expected(n)
    assert p.stalled == 0 and p.waiting == (0, 0)


@pytest.mark.parametrize("seed", range(10))
def test_random_losses_match_the_order_oracle(seed):
    """Seeded: 2% of each topic lost, arriving in publication order (a reliable stream's repair gaps)."""
    rng = random.Random(seed)
    n = 400
    torques, speeds = _plant(n)
    lost_t = {k for k in range(1, n + 1) if rng.random() < 0.02}
    lost_s = {k for k in range(1, n + 1) if rng.random() < 0.02 and k not in lost_t}
    lost_s.discard(n)  # the last period's speed closes the run (a lost last speed is never known)
    lost_t -= {1, n}  # the first period pairs (before it a speed is a start-up sample); the last closes
    # a lost speed then the next period's lost torque read as one period (order cannot tell them apart)
    lost_t -= {k + 1 for k in lost_s}
    tq = [m for k, m in enumerate(torques, start=1) if k not in lost_t]
    sp = [speeds[0]] + [m for k, m in enumerate(speeds[1:], start=1) if k not in lost_s]
    got = _feed(SurfacePairer(FakeClock()), sorted(tq + sp, key=lambda m: m[1]))
    want, last_u = [], 0.0
    for k in range(1, n + 1):
        if k in lost_t:
            want.append(Sample(last_u, None))
            continue
        last_u = 1000.0 + k
        want.append(Sample(last_u, None if k in lost_s else 12.0 + k * 1e-3))
    assert got == want, (len(got), len(want))
