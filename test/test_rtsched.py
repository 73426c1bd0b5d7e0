"""The real-time loop's share of the machine (drill_twin.runtime.rtsched): the collector policy on a fake
collector and the real one, and SCHED_FIFO in a child process. No DDS."""

from __future__ import annotations

import gc
import os

import pytest

from drill_twin.runtime.rtsched import QuietGC
from rosutil import may_use_fifo


class FakeGC:
    def __init__(self) -> None:
        self.enabled, self.calls = True, []

    def isenabled(self) -> bool:
        return self.enabled

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def freeze(self) -> None:
        self.calls.append("freeze")

    def collect(self, generation: int = 2) -> int:
        self.calls.append(generation)
        return 0


def test_quiet_gc_freezes_turns_collection_off_and_collects_only_when_asked():
    fake = FakeGC()
    with QuietGC(full_every=3, collector=fake) as quiet:
        assert fake.calls == [2, "freeze"] and not fake.enabled  # a full collection, then the freeze
        for _ in range(6):
            quiet.collect()
    assert fake.calls[2:] == [1, 1, 2, 1, 1, 2]  # young generations; every third time all of them
    assert fake.enabled


def test_quiet_gc_leaves_a_disabled_collector_disabled():
    fake = FakeGC()
    fake.disable()
    with QuietGC(collector=fake):
        pass
    assert not fake.enabled


def test_quiet_gc_on_the_real_collector():
    was = gc.isenabled()
    with QuietGC() as quiet:
        assert not gc.isenabled()
        quiet.collect()
    assert gc.isenabled() == was
    gc.unfreeze()


# --------------------------------------------------------------------------- SCHED_FIFO
_FIFO_CHILD = """
import json, os, sys, threading
from drill_twin.errors import SchedulingError
from drill_twin.runtime.rtsched import set_fifo_priority
stop = threading.Event()
before = threading.Thread(target=stop.wait)  # a thread that exists already (as a node's DDS threads do)
before.start()
try:
    n = set_fifo_priority(int(sys.argv[1]))
except SchedulingError as err:
    print(json.dumps({"error": str(err)}))
    stop.set()
    sys.exit(0)
after = threading.Thread(target=stop.wait)  # made later: inherits the policy
after.start()
tids = [int(t) for t in os.listdir(f"/proc/{os.getpid()}/task")]
print(json.dumps({"n": n, "policies": [os.sched_getscheduler(t) for t in tids],
                  "priorities": [os.sched_getparam(t).sched_priority for t in tids]}))
stop.set()
"""


def test_fifo_priority_reaches_every_thread_of_the_process_or_says_why_not():
    """In a child process (this one stays at the normal policy): the threads that exist and those made
    after; where the policy is not permitted, the error names what to do."""
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", _FIFO_CHILD, "5"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    if may_use_fifo(5):
        assert out.get("error") is None, out
        assert out["n"] >= 2  # the main thread and the one that existed
        assert set(out["policies"]) == {os.SCHED_FIFO} and set(out["priorities"]) == {5}, out
    else:
        assert "not permitted" in out["error"] and "rtprio" in out["error"], out


def test_fifo_priority_not_permitted_is_one_clear_error(monkeypatch):
    from drill_twin.errors import SchedulingError
    from drill_twin.runtime import rtsched

    def refuse(*a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(rtsched.os, "sched_setscheduler", refuse)
    with pytest.raises(SchedulingError, match=r"SCHED_FIFO 10 not permitted here \(Operation not permitted\): run as "
                                              r"root, give the process CAP_SYS_NICE, or give the user an rtprio limit"):
        rtsched.set_fifo_priority(10)


@pytest.mark.parametrize("bad", [0, 100, -1, 2.5, True, "10"])
def test_fifo_priority_out_of_range_is_a_config_error(bad):
    from drill_twin.errors import ConfigError
    from drill_twin.runtime.rtsched import set_fifo_priority

    with pytest.raises(ConfigError, match=r"rt_priority must be an integer in \[1, 99\]"):
        set_fifo_priority(bad)
