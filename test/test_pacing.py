"""The plant's timing state machines (drill_twin.runtime.pacing) on made-up times: no DDS, no sleeping."""

from __future__ import annotations

import math

import pytest

from drill_twin.runtime.pacing import Due, MonitorBatcher, RealtimePacer

P = 0.01  # 100 Hz


def test_on_time_ticks_step_one_period_each():
    pacer = RealtimePacer(P)
    pacer.start(100.0, 0)
    steps = 0
    for k in range(1, 50):
        due = pacer.tick(100.0 + k * P, steps)
        assert due == Due(1)
        steps += due.steps
    assert steps == 49


def test_early_tick_steps_nothing_and_a_tick_5_percent_early_is_on_time():
    pacer = RealtimePacer(P)
    pacer.start(0.0, 0)
    assert pacer.tick(0.5 * P, 0) == Due(0)
    assert pacer.tick(0.96 * P, 0) == Due(1)  # timer granularity: a hair early is the period's tick
    assert pacer.tick(0.9 * P, 0) == Due(0)


def test_next_due_is_the_absolute_deadline_of_the_next_state_and_its_tick_steps_it():
    pacer = RealtimePacer(P)
    pacer.start(100.0, 0)
    steps = 0
    for k in range(1, 300):  # waking exactly at each deadline: one period each, no drift off the grid
        now = pacer.next_due(steps)
        assert now == pytest.approx(100.0 + k * P, abs=1e-9)
        due = pacer.tick(now, steps)
        assert due == Due(1)
        steps += due.steps
    late = pacer.next_due(steps) + 2.5 * P  # a late wake catches up; the next deadline is back on the grid
    steps += pacer.tick(late, steps).steps
    assert pacer.next_due(steps) == pytest.approx(100.0 + (steps + 1) * P, abs=1e-9)
    pacer.tick(pacer.next_due(steps) + 10 * P, steps)  # far behind: a new time base
    assert pacer.next_due(steps + 1) == pytest.approx(pacer.t0 + P)


def test_a_late_tick_catches_up_and_counts_a_miss():
    pacer = RealtimePacer(P, max_catch_up=5)
    pacer.start(0.0, 0)
    assert pacer.tick(3.2 * P, 0) == Due(3, missed=True)  # states 1, 2 and 3 are due
    assert pacer.tick(4.0 * P, 3) == Due(1)  # back on the grid


def test_far_behind_sim_time_slips_instead_of_racing():
    pacer = RealtimePacer(P, max_catch_up=5)
    pacer.start(0.0, 0)
    due = pacer.tick(20.0 * P, 0)  # 20 periods late (a stalled machine)
    assert due == Due(1, missed=True, slipped=19)
    # a new time base: the step just taken (state 1) is now; the next is due one period later
    assert pacer.tick(20.5 * P, 1) == Due(0)
    assert pacer.tick(21.0 * P, 1) == Due(1)


def test_exactly_max_catch_up_is_caught_up():
    pacer = RealtimePacer(P, max_catch_up=5)
    pacer.start(0.0, 0)
    assert pacer.tick(5.0 * P, 0) == Due(5, missed=True)


@pytest.mark.parametrize("period, catch", [(0.0, 5), (-1.0, 5), (P, 0)])
def test_bad_pacer_settings(period, catch):
    with pytest.raises(ValueError):
        RealtimePacer(period, catch)


def test_monitor_batches_every_period_and_at_the_end():
    mon = MonitorBatcher(0.0625)  # binary-exact times: a batch every 4 rows of 1/64 s
    rows = [(k * P, 0.0, 1.0, 2.0, math.nan, math.nan, math.nan) for k in range(11)]
    batches = []
    for k, row in enumerate(rows):
        now = 8.0 + k / 64
        mon.add(now, row)
        if mon.due(now, final=k == len(rows) - 1):
            batches.append(mon.take(now, readers=True))
    # the first batch is due one period after the first row: rows 0..4; then 5..8; the rest at the end
    assert [len(b) // 7 for b in batches] == [5, 4, 2]
    assert [x for b in batches for x in b[0::7]] == [r[0] for r in rows]  # every step, in order, once


def test_monitor_buffers_only_while_someone_reads():
    mon = MonitorBatcher(0.05)
    mon.add(0.0, (1.0,))
    assert mon.take(0.06, readers=False) is None  # nobody read: nothing sent, buffering stops
    mon.add(0.07, (2.0,))
    assert mon.rows == []
    assert mon.take(0.2, readers=True) is None  # a reader came: buffering resumes from the next row
    mon.add(0.21, (3.0,))
    assert mon.take(0.3, readers=True) == [3.0]
