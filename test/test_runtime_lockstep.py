"""The lock-step loop's state machines (drill_twin.runtime.lockstep) on a fake clock: no DDS, no sleeping."""

from __future__ import annotations

import pytest

from drill_twin.runtime.lockstep import (FIRST_RESEND_S, REPLY_POLL_S, AckBudget, ConflictHold, Lockstep,
                                         ReplyEvent, ReplyWait, unsolicited)

SPIN, GOT, TIMEOUT, RESEND, CONFLICT = (ReplyEvent.SPIN, ReplyEvent.GOT, ReplyEvent.TIMEOUT, ReplyEvent.RESEND,
                                        ReplyEvent.CONFLICT)


class FakeClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def drive(wait, clock, replied_at=None, limit_s=1e5):
    """Poll ``wait`` as the node does (a reply from ``replied_at`` on), advancing the clock by each spin.

    Returns (the final event, its time, the times of the re-sends)."""
    t_start, resends = clock.t, []
    while True:
        ev = wait.poll(replied_at is not None and clock.t >= replied_at)
        if ev is SPIN:
            assert 0 < wait.wait_s <= REPLY_POLL_S
            clock.t += wait.wait_s
        elif ev is RESEND:
            resends.append(clock.t - t_start)
        else:
            return ev, clock.t - t_start, resends
        assert clock.t - t_start < limit_s, "the wait did not end"


def test_a_reply_that_is_there_is_got_at_once():
    clock = FakeClock()
    assert ReplyWait(clock, 0.5).poll(replied=True) is GOT


def test_a_conflict_comes_before_a_reply():
    clock = FakeClock()
    assert ReplyWait(clock, 0.5).poll(replied=True, conflict=True) is CONFLICT


def test_no_reply_times_out_after_the_reply_timeout_spinning_at_most_100_ms_at_a_time():
    clock = FakeClock()
    wait = ReplyWait(clock, 0.45)
    seen = []
    while (ev := wait.poll(False)) is SPIN:
        seen.append(wait.wait_s)
        clock.t += wait.wait_s
    assert ev is TIMEOUT
    assert seen == pytest.approx([0.1, 0.1, 0.1, 0.1, 0.05])  # the last spin ends at the deadline


def test_a_reply_within_the_timeout_is_got():
    clock = FakeClock()
    ev, t, resends = drive(ReplyWait(clock, 0.5), clock, replied_at=clock.t + 0.3)
    assert ev is GOT and t == pytest.approx(0.3) and resends == []


def test_without_a_timeout_the_wait_never_ends_by_itself():
    clock = FakeClock()
    wait = ReplyWait(clock, None)
    for _ in range(1000):
        assert wait.poll(False) is SPIN and wait.wait_s == REPLY_POLL_S
        clock.t += 60.0
    assert wait.poll(True) is GOT


def test_a_held_conflict_restarts_the_wait():
    clock = FakeClock()
    wait = ReplyWait(clock, 0.5)
    clock.t += 0.4
    assert wait.poll(False, conflict=True) is CONFLICT
    clock.t += 5.0  # the host held the conflict out for 5 s
    wait.conflict_held()
    ev, t, _ = drive(wait, clock)
    assert ev is TIMEOUT and t == pytest.approx(0.5)  # the whole reply timeout again, from the hold's end


def test_the_first_sample_is_sent_again_every_3_s_until_the_startup_timeout():
    clock = FakeClock()
    logs = []
    ls = Lockstep(clock, 10.0, log=lambda lvl, text: logs.append((lvl, text)))
    wait = ls.await_reply(0.5)
    ev, t, resends = drive(wait, clock)
    assert ev is TIMEOUT and t == pytest.approx(10.0)
    assert resends == pytest.approx([3.0, 6.0, 9.0])  # then a last round of 1 s
    assert ls.first_resends == 3
    assert ls.why == "no reply to the first top_drive/speed sample within 10 s"
    assert [lvl for lvl, _ in logs] == ["warning"] * 3
    assert logs[0][1].startswith(f"no reply to the first top_drive/speed sample within {FIRST_RESEND_S:g} s: "
                                 "sending it again")


def test_a_reply_to_the_re_sent_first_sample_ends_the_wait():
    clock = FakeClock()
    ls = Lockstep(clock, 60.0)
    ev, t, resends = drive(ls.await_reply(0.5), clock, replied_at=clock.t + 3.2)
    assert ev is GOT and t == pytest.approx(3.2) and resends == pytest.approx([3.0])
    assert ls.first_resends == 1


def test_the_first_sample_waits_at_least_the_reply_timeout():
    clock = FakeClock()
    ls = Lockstep(clock, 0.2)
    ev, t, resends = drive(ls.await_reply(0.5), clock)
    assert ev is TIMEOUT and t == pytest.approx(0.5) and resends == []


def test_startup_timeout_zero_waits_for_the_first_reply_forever_re_sending():
    clock = FakeClock()
    ls = Lockstep(clock, 0.0)
    ev, t, resends = drive(ls.await_reply(0.5), clock, replied_at=clock.t + 100.0)
    assert ev is GOT and t == pytest.approx(100.0, abs=REPLY_POLL_S)  # (within one spin: float sums of 0.1 s)
    assert len(resends) == 33 and resends[-1] == pytest.approx(99.0)


def test_a_conflict_on_the_first_sample_restarts_the_round_not_the_startup_timeout():
    clock = FakeClock()
    ls = Lockstep(clock, 4.0)
    wait = ls.await_reply(0.5)
    clock.t += 2.5
    assert wait.poll(False, conflict=True) is CONFLICT
    clock.t += 1.0
    wait.conflict_held()  # at 3.5 s: the round (3 s) starts over, the 4 s deadline does not
    ev, t, resends = drive(wait, clock)
    assert ev is TIMEOUT and t == pytest.approx(3.0) and resends == []


def test_later_samples_wait_the_reply_timeout_and_are_never_re_sent():
    clock = FakeClock()
    ls = Lockstep(clock, 60.0, command_name="speed_ref")
    ls.stepped()
    ev, t, resends = drive(ls.await_reply(0.25), clock)
    assert ev is TIMEOUT and t == pytest.approx(0.25) and resends == []
    assert ls.why == "no speed_ref reply within 0.25 s"
    assert ls.first_resends == 0


def test_the_reply_timeout_is_read_per_sample():
    clock = FakeClock()
    ls = Lockstep(clock, 60.0)
    ls.stepped()
    assert drive(ls.await_reply(0.5), clock)[1] == pytest.approx(0.5)
    assert drive(ls.await_reply(2.0), clock)[1] == pytest.approx(2.0)  # a runtime change of reply_timeout_s
    assert ls.why == "no torque_cmd reply within 2 s"


def test_a_conflict_hold_publishes_diagnostics_each_second_and_logs_each_10_s():
    clock = FakeClock(0.0)
    hold = ConflictHold(clock, "more than one publisher on top_drive/torque_cmd")
    assert hold.holding(2) and hold.holding(3) and not hold.holding(1) and not hold.holding(0)
    diags, logs = [], []
    for _ in range(400):  # 25 s of spins of 1/16 s (binary-exact times)
        clock.t += 0.0625
        diag, log = hold.after_spin()
        if diag:
            diags.append(clock.t)
        if log:
            logs.append(clock.t)
    assert diags == [float(k) for k in range(1, 26)]
    assert logs == [10.0, 20.0]
    assert hold.line(2) == "more than one publisher on top_drive/torque_cmd: 2 matched; still not stepping"


def test_the_ack_budget_is_spent_across_topics():
    clock = FakeClock()
    acks = AckBudget(clock, 30.0)
    assert acks.remaining() == pytest.approx(30.0)
    clock.t += 12.0  # the first topic's readers took 12 s
    assert acks.remaining() == pytest.approx(18.0)
    clock.t += 20.0
    assert acks.remaining() == 0.0  # spent: the rest get no wait at all
    assert acks.warning() is None
    acks.missed("/dmm/tob")
    acks.missed("/diagnostics")
    assert acks.unacked == ["/dmm/tob", "/diagnostics"]
    assert acks.warning() == ("not every reader acknowledged the last samples within 30 s (ack_timeout_s) on "
                              "/dmm/tob, /diagnostics: they may have lost some")


def test_a_reply_received_before_its_sample_went_out_is_unsolicited():
    published = 1_700_000_000_000_000_000
    assert unsolicited(published - 1, published)  # answers an earlier sample
    assert not unsolicited(published, published) and not unsolicited(published + 10, published)
    assert not unsolicited(0, published)  # no receive time: taken
