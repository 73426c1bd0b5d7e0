"""The plant's start-up handshake (drill_twin.runtime.handshake) on a fake graph and a fake clock: no DDS."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass, field

import pytest

from drill_twin.errors import ConfigError
from drill_twin.runtime.handshake import (DISCOVERY_SETTLE_S, MATCH_GRACE_S, POLL_S, SETTLE_S, UNMATCHED_WAIT_S,
                                          Handshake, discovery_settle_left, other_clock_fault, parse_awaited,
                                          unmatched_outputs)

SPEED, CMD, BIT = "/top_drive/speed", "/top_drive/torque_cmd", "/dmm/bit_speed"
CTRL = ("/", "controller_node")
VIEW = ("/", "view_node")


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@dataclass
class FakeGraph:
    """The plant's endpoints and graph as plain numbers and node lists."""

    speed: int = 0  # readers our top_drive/speed writer matched
    cmd: int = 0  # writers our command reader matched
    dmm: int = 0
    writer_nodes: dict[str, list] = field(default_factory=dict)
    reader_nodes: dict[str, list] = field(default_factory=dict)
    outs: list[tuple[str, int, int]] = field(default_factory=list)

    def speed_matched(self) -> int:
        return self.speed

    def cmd_matched(self) -> int:
        return self.cmd

    def dmm_matched(self) -> int:
        return self.dmm

    def writers(self, topic: str) -> list:
        return list(self.writer_nodes.get(topic, []))

    def readers(self, topic: str) -> list:
        return list(self.reader_nodes.get(topic, []))

    def outputs(self) -> list[tuple[str, int, int]]:
        return list(self.outs)


def controller_graph(**kw) -> FakeGraph:
    """A controller matched both ways: it writes torque_cmd and reads top_drive/speed (our only reader)."""
    return FakeGraph(speed=1, cmd=1, writer_nodes={CMD: [CTRL]}, reader_nodes={SPEED: [CTRL]},
                     outs=[(SPEED, 1, 1)], **kw)


def make(clock, timeout=60.0, **kw):
    logs: list[tuple[str, str]] = []
    hs = Handshake(clock, timeout, SPEED, CMD, log=lambda lvl, text: logs.append((lvl, text)), **kw)
    return hs, logs


def run(hs, g, clock, limit_s=1e6, on_poll=None):
    """Poll until the handshake is over, advancing the fake clock by what each poll asks; the waits asked."""
    waits = []
    while True:
        if on_poll is not None:
            on_poll(clock.t, g)
        wait = hs.poll(g)
        if wait is None:
            return waits
        assert 0 < wait <= POLL_S + 1e-12
        waits.append(wait)
        clock.t += wait
        assert clock.t < 100.0 + limit_s, "the handshake did not end"


def test_a_controller_matched_both_ways_starts_at_once_after_the_settle():
    clock = FakeClock()
    hs, logs = make(clock)
    g = controller_graph()
    assert hs.controller_matched(g)
    waits = run(hs, g, clock)
    assert hs.matched is True and hs.conflict is None and hs.phase == "done"
    assert sum(waits) == pytest.approx(SETTLE_S)  # only the settle: polled twice a few ms apart
    assert any(lvl == "info" and "controller matched after 0.010 s" in t for lvl, t in logs)
    assert not any(lvl == "warning" for lvl, _ in logs)


def test_no_controller_times_out_and_starts_on_the_fallback():
    clock = FakeClock()
    hs, logs = make(clock, timeout=5.0)
    g = FakeGraph()
    waits = run(hs, g, clock)
    assert hs.matched is False
    assert sum(waits) == pytest.approx(5.0 + SETTLE_S)
    assert ("warning", "no controller after 5 s: starting on the fallback") in logs
    assert not any("controller matched" in t for _, t in logs)


def test_startup_timeout_zero_waits_forever():
    clock = FakeClock()
    hs, _ = make(clock, timeout=0.0)
    g = FakeGraph()
    for _ in range(1000):
        assert hs.poll(g) == POLL_S
        clock.t += 3600.0  # an hour between looks: still waiting
    assert hs.matched is None and hs.phase == "controller"


def test_the_waiting_line_comes_after_2_s_then_every_10_s():
    clock = FakeClock()
    hs, logs = make(clock, timeout=25.0)
    run(hs, FakeGraph(), clock)
    waiting = [t for _, t in logs if t.startswith("waiting for a controller")]
    assert len(waiting) == 3  # at 2, 12 and 22 s
    assert waiting[0] == f"waiting for a controller on {CMD} (and subscribers of {SPEED})"


def test_a_reader_that_is_not_the_controller_is_not_taken_for_it():
    """A view reads top_drive/speed and the controller only writes (its reader not yet on our graph):
    sample 0 would be lost, so the handshake waits, up to the grace, for the controller's reader."""
    clock = FakeClock()
    hs, _ = make(clock)
    g = FakeGraph(speed=1, cmd=1, writer_nodes={CMD: [CTRL]}, reader_nodes={SPEED: [VIEW]})
    assert not hs.controller_matched(g)
    clock.t += 1.0
    assert not hs.controller_matched(g)
    g.reader_nodes[SPEED] = [VIEW, CTRL]
    g.speed = 2
    assert hs.controller_matched(g)  # the controller's reader came and is matched: at once


def test_a_split_controller_is_accepted_after_the_grace():
    clock = FakeClock()
    hs, _ = make(clock)
    split = FakeGraph(speed=1, cmd=1, writer_nodes={CMD: [("/", "writer")]}, reader_nodes={SPEED: [("/", "reader")]})
    assert not hs.controller_matched(split)
    clock.t += MATCH_GRACE_S - 0.001
    assert not hs.controller_matched(split)
    clock.t += 0.001
    assert hs.controller_matched(split)


def test_a_graph_reader_our_writer_has_not_matched_holds_the_start():
    clock = FakeClock()
    hs, _ = make(clock)
    g = controller_graph()
    g.reader_nodes[SPEED] = [CTRL, ("/", "recorder")]  # two readers on the graph, one matched
    assert not hs.controller_matched(g)
    g.speed = 2
    assert hs.controller_matched(g)


def test_the_grace_starts_again_when_an_end_is_lost():
    clock = FakeClock()
    hs, _ = make(clock)
    split = FakeGraph(speed=1, cmd=1, writer_nodes={CMD: [("/", "w")]}, reader_nodes={SPEED: [("/", "r")]})
    assert not hs.controller_matched(split)
    clock.t += 1.5
    split.cmd = 0  # the writer went away
    assert not hs.controller_matched(split)
    split.cmd = 1
    clock.t += 1.0  # 2.5 s since the first look, 1 s since it came back
    assert not hs.controller_matched(split)
    clock.t += MATCH_GRACE_S
    assert hs.controller_matched(split)


def test_a_fake_clock_at_zero_still_starts_the_grace():
    clock = FakeClock(0.0)
    hs, _ = make(clock)
    split = FakeGraph(speed=1, cmd=1, writer_nodes={CMD: [("/", "w")]}, reader_nodes={SPEED: [("/", "r")]})
    assert not hs.controller_matched(split)
    clock.t = 1.0
    assert not hs.controller_matched(split)  # the grace began at t = 0, not at 1
    clock.t = MATCH_GRACE_S
    assert hs.controller_matched(split)


def test_min_dmm_subscribers_are_waited_for():
    clock = FakeClock()
    hs, _ = make(clock, min_dmm_subscribers=2)
    g = controller_graph(dmm=1)
    assert not hs.controller_matched(g)
    g.dmm = 2
    assert hs.controller_matched(g)


def test_an_awaited_node_and_every_graph_subscriber_are_waited_for():
    clock = FakeClock()
    hs, _ = make(clock, awaited=[("recorder", BIT)])
    g = controller_graph()
    g.outs = [(SPEED, 1, 1), (BIT, 0, 0)]
    assert not hs.controller_matched(g)  # the recorder is not on the graph yet
    g.reader_nodes[BIT] = [("/", "recorder")]
    g.outs = [(SPEED, 1, 1), (BIT, 0, 1)]
    assert not hs.controller_matched(g)  # on the graph, not matched by our writer yet
    g.outs = [(SPEED, 1, 1), (BIT, 1, 1)]
    assert hs.controller_matched(g)


def test_unmatched_subscribers_are_waited_for_up_to_2_s_then_named():
    clock = FakeClock()
    hs, logs = make(clock)
    g = controller_graph()
    g.outs = [(SPEED, 1, 1), (BIT, 0, 1)]  # a DMM reader our writer never matches (incompatible QoS)
    waits = run(hs, g, clock)
    assert hs.matched is True and hs.unmatched == [BIT]
    assert sum(waits) == pytest.approx(SETTLE_S + UNMATCHED_WAIT_S)
    assert ("warning", f"starting with unmatched subscribers on {BIT} (incompatible QoS?)") in logs


def test_a_subscriber_matched_during_the_wait_ends_it_without_a_warning():
    clock = FakeClock()
    hs, logs = make(clock)
    g = controller_graph()
    g.outs = [(SPEED, 1, 1), (BIT, 0, 1)]
    t_match = clock.t + SETTLE_S + 0.5

    def match_late(t, graph):
        if t >= t_match:
            graph.outs = [(SPEED, 1, 1), (BIT, 1, 1)]

    waits = run(hs, g, clock, on_poll=match_late)
    assert hs.unmatched == []
    assert sum(waits) == pytest.approx(SETTLE_S + 0.5, abs=2 * POLL_S)  # (float sums of 5 ms)
    assert not any(lvl == "warning" for lvl, _ in logs)


def test_a_controller_arriving_later_is_taken_when_it_matches():
    clock = FakeClock()
    hs, logs = make(clock)
    g = FakeGraph()
    t_come = clock.t + 3.0

    def arrive(t, graph):
        if t >= t_come and not graph.cmd:
            graph.__dict__.update(controller_graph().__dict__)

    waits = run(hs, g, clock, on_poll=arrive)
    assert hs.matched is True
    assert sum(waits) == pytest.approx(3.0 + SETTLE_S, abs=POLL_S)
    assert any("controller matched after 3.01" in t for _, t in logs)


def test_two_matched_command_publishers_at_the_end_are_a_conflict():
    clock = FakeClock()
    hs, _ = make(clock)
    g = controller_graph()
    g.cmd = 2
    run(hs, g, clock)
    assert hs.conflict == "2 matched at the start"


def test_unmatched_outputs():
    g = FakeGraph(outs=[("/a", 1, 1), ("/b", 0, 1), ("/c", 0, 0), ("/d", 1, 3)])
    assert unmatched_outputs(g) == ["/b", "/d"]


def test_another_clock_publisher_is_a_fault():
    assert other_clock_fault("/clock", 1) is None
    text = other_clock_fault("/clock", 2)
    assert text is not None and "another sim-time source publishes /clock" in text and "(2 publishers" in text


# --------------------------------------------------------------------------- the real-time discovery settle
def test_the_match_time_is_kept_and_the_clock_waits_out_the_announcement_period_from_it():
    clock = FakeClock()
    hs, _ = make(clock)
    g = controller_graph()
    g.cmd = 0  # the controller's writer is matched 3 s later
    run(hs, g, clock, on_poll=lambda t, g: setattr(g, "cmd", 1 if t >= 103.0 else 0))
    assert hs.matched is True and hs.matched_at == pytest.approx(103.0, abs=POLL_S)
    assert DISCOVERY_SETTLE_S > 3.0  # Fast DDS announces a participant every 3 s
    left = discovery_settle_left(clock.t, hs.matched_at, DISCOVERY_SETTLE_S)
    assert left == pytest.approx(hs.matched_at + DISCOVERY_SETTLE_S - clock.t) and 0 < left < DISCOVERY_SETTLE_S
    assert discovery_settle_left(hs.matched_at + 10.0, hs.matched_at, DISCOVERY_SETTLE_S) == 0.0  # (a cold start)
    assert discovery_settle_left(clock.t, hs.matched_at, 0.0) == 0.0  # discovery_settle_s 0: no wait


def test_no_controller_means_no_settle():
    clock = FakeClock()
    hs, _ = make(clock, timeout=1.0)
    run(hs, FakeGraph(), clock)
    assert hs.matched is False and hs.matched_at is None
    assert discovery_settle_left(clock.t, hs.matched_at, DISCOVERY_SETTLE_S) == 0.0


# --------------------------------------------------------------------------- await_subscriber
OUTPUTS = ["/rig1/top_drive/speed", "/rig1/top_drive/torque", "/rig1/dmm/bit_speed", "/rig1/twin/monitor"]


def resolve(topic: str) -> str:  # as a node in /rig1 qualifies a relative name
    return topic if topic.startswith("/") else "/rig1/" + topic


def test_await_subscriber_names_nodes_and_their_topics_in_the_plants_namespace():
    got = parse_awaited(" recorder , estimator_node:top_drive/speed,view:twin/monitor, x:/rig1/dmm/bit_speed,",
                        OUTPUTS, resolve, "/rig1/dmm/bit_speed")
    assert got == (("recorder", "/rig1/dmm/bit_speed"), ("estimator_node", "/rig1/top_drive/speed"),
                   ("view", "/rig1/twin/monitor"), ("x", "/rig1/dmm/bit_speed"))
    assert parse_awaited("", OUTPUTS, resolve, "/rig1/dmm/bit_speed") == ()


@pytest.mark.parametrize("value", ["estimator_node:top_drive/sped", ":top_drive/speed", "n:/top_drive/speed",
                                   "n:twin/nothing"])
def test_a_bad_await_subscriber_entry_names_itself_and_the_outputs(value):
    with pytest.raises(ConfigError) as err:
        parse_awaited(f"recorder,{value}", OUTPUTS, resolve, "/rig1/dmm/bit_speed")
    text = str(err.value)
    assert f"entry '{value}'" in text and "/rig1/twin/monitor" in text and "NODE:TOPIC" in text


def test_rclpy_stays_out_of_the_runtime_state_machines():
    code = ("import sys, drill_twin.runtime.handshake, drill_twin.runtime.lockstep, drill_twin.runtime.diagnostics, "
            "drill_twin.runtime.pacing; print('rclpy' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stderr
