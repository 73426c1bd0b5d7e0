"""The real-time loop's collector policy (drill_twin.runtime.rtsched), on a fake collector and the real one:
no DDS."""

from __future__ import annotations

import gc

from drill_twin.runtime.rtsched import QuietGC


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
