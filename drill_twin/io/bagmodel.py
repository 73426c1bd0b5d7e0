"""What reading a bag gives: records (series, topics, info, raw messages) and topic matching.

The leaf of the bag modules: no reader here, no rclpy. Times are int64 nanoseconds
(the log time a bag stores for each message).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError

__all__ = ["FloatSeries", "TopicInfo", "BagInfo", "RepairResult", "RawTopic", "RawMessages", "TopicData",
           "BagContents", "match_topic", "could_match", "listing"]


@dataclass(frozen=True)
class FloatSeries:
    """One topic's samples. ``t_ns``: int64 log time [ns since epoch, or sim time]; ``values``: float64, as logged."""

    topic: str
    msgtype: str
    t_ns: NDArray[np.int64]
    values: NDArray[np.float64]

    def __post_init__(self) -> None:
        if self.t_ns.ndim != 1 or self.values.ndim != 1 or self.t_ns.shape != self.values.shape:
            raise BagError(f"FloatSeries {self.topic}: t_ns and values must be 1-D of one length, "
                           f"got {self.t_ns.shape} and {self.values.shape}")

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def t_s(self) -> NDArray[np.float64]:
        """Log time [s] relative to this series' first sample."""
        if len(self) == 0:
            return np.empty(0)
        return (self.t_ns - self.t_ns[0]).astype(np.float64) * 1e-9


@dataclass(frozen=True)
class TopicInfo:
    """A topic in a bag: count and first/last log time [ns]."""

    name: str
    msgtype: str
    count: int
    start_ns: int
    end_ns: int
    numeric: bool

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9 if self.count else 0.0

    @property
    def rate_hz(self) -> float:
        """Mean message rate [Hz]: (count - 1) / (last - first); 0 with fewer than two messages."""
        d = self.duration_s
        return (self.count - 1) / d if self.count > 1 and d > 0 else 0.0


@dataclass(frozen=True)
class BagInfo:
    """What :func:`~drill_twin.io.bags.bag_info` found.

    ``damage`` is None for an intact, closed bag; ``warnings`` lists what may mislead
    (e.g. counts that disagree with ``metadata.yaml``).
    """

    path: Path
    format: str
    files: tuple[Path, ...]
    topics: tuple[TopicInfo, ...]
    damage: str | None = None
    warnings: tuple[str, ...] = ()

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def start_ns(self) -> int:
        used = [t.start_ns for t in self.topics if t.count]
        return min(used) if used else 0

    @property
    def end_ns(self) -> int:
        used = [t.end_ns for t in self.topics if t.count]
        return max(used) if used else 0

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def topic(self, name: str) -> TopicInfo:
        """The topic ``name`` (same matching as :func:`~drill_twin.io.bags.read_float_series`)."""
        actual = match_topic(name, [t.name for t in self.topics], self.path, listing(self.topics))
        return next(t for t in self.topics if t.name == actual)


@dataclass(frozen=True)
class RepairResult:
    """What :func:`~drill_twin.io.bags.repair_bag` did."""

    path: Path
    actions: tuple[str, ...]
    info: BagInfo


@dataclass(frozen=True)
class RawTopic:
    """A topic to republish: bag name, ROS 2 type, offered QoS profiles as recorded (may be empty)."""

    name: str
    msgtype: str
    qos: tuple[dict[str, Any], ...] = ()


@dataclass(frozen=True)
class RawMessages:
    """Serialized ROS 2 (CDR) messages of a bag in log-time order (stable for equal times).

    ``topic_index[k]`` indexes ``topics``; ``t_ns[k]`` is the log time [ns]; ``data[k]`` the CDR bytes.
    """

    path: Path
    format: str
    topics: tuple[RawTopic, ...]
    topic_index: NDArray[np.int64]
    t_ns: NDArray[np.int64]
    data: tuple[bytes, ...]
    damage: str | None = None

    def __len__(self) -> int:
        return len(self.data)

    def window(self, start_s: float | None = None, end_s: float | None = None) -> RawMessages:
        """The messages from ``start_s`` to ``end_s`` [s after the first message], both optional."""
        if start_s is None and end_s is None:
            return self
        rel = self.t_ns - self.t_ns[0]
        keep = np.ones(len(rel), dtype=bool)
        if start_s is not None:
            keep &= rel >= round(start_s * 1e9)
        if end_s is not None:
            keep &= rel <= round(end_s * 1e9)
        if not keep.any():
            span = rel[-1] * 1e-9
            upto = "the end" if end_s is None else f"{end_s:g} s"
            raise BagError(f"bag {self.path}: no messages from {start_s or 0:g} s to {upto} "
                           f"(the bag spans 0 to {span:.3f} s)")
        idx = np.flatnonzero(keep)
        return RawMessages(self.path, self.format, self.topics, self.topic_index[idx], self.t_ns[idx],
                           tuple(self.data[k] for k in idx), self.damage)


# --------------------------------------------------------------------------- what a reader fills
@dataclass
class TopicData:
    """One topic while a reader reads: type, count, first/last time and (if kept) times and payloads.

    ``encoding``: the message encoding ('cdr' for ROS 2, 'ros1' for ROS 1 bags; anything
    else cannot be decoded).
    """

    name: str
    msgtype: str
    fielddefs: Any = None
    count: int = 0
    start: int = 2**63 - 1
    end: int = 0
    keep: bool = False
    t: list[int] = field(default_factory=list)
    raw: list[bytes] = field(default_factory=list)
    extra_types: set[str] = field(default_factory=set)
    encoding: str = "cdr"

    def add(self, t: int, raw: bytes) -> None:
        self.count += 1
        if t < self.start:
            self.start = t
        if t > self.end:
            self.end = t
        if self.keep:
            self.t.append(t)
            self.raw.append(raw)


@dataclass
class BagContents:
    """What a :class:`~drill_twin.io.bagformats.BagReader` returns."""

    path: Path
    format: str
    files: tuple[Path, ...]
    topics: dict[str, TopicData]
    damage: str | None
    cdr: bool
    typestore: Any
    deserialize: Callable[[bytes, str], Any] | None = None
    qos: dict[str, tuple[dict[str, Any], ...]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- topic names
def listing(topics: Iterable[TopicInfo | TopicData]) -> str:
    """``name (type, N msgs), ...`` sorted by name."""
    parts = [f"{t.name} ({t.msgtype}, {t.count} msgs)" for t in sorted(topics, key=lambda t: t.name)]
    return ", ".join(parts) if parts else "no topics at all"


def match_topic(requested: str, names: Sequence[str], path: Path | str = "", listing: str | None = None) -> str:
    """The bag topic that ``requested`` names (exact, up to a leading '/', or unique namespaced suffix)."""
    if requested in names:
        return requested
    bare = requested.lstrip("/")
    same = [n for n in names if n.lstrip("/") == bare]
    if len(same) == 1:
        return same[0]
    cand = same or ([n for n in names if n.endswith("/" + bare)] if not requested.startswith("/") else [])
    if len(cand) == 1:
        return cand[0]
    what = listing if listing is not None else ", ".join(names) or "no topics at all"
    if len(cand) > 1:
        raise BagError(f"topic {requested!r} is ambiguous in {path}: it matches {', '.join(cand)}; give the full name")
    raise BagError(f"topic {requested!r} not in {path}; the bag has: {what}")


def could_match(requested: Sequence[str]) -> Callable[[str], bool]:
    """A cheap filter: may bag topic ``name`` be one of ``requested`` (keeps payloads of those only)."""
    bares = [r.lstrip("/") for r in requested]
    rel = [r.lstrip("/") for r in requested if not r.startswith("/")]

    def keep(name: str) -> bool:
        b = name.lstrip("/")
        return b in bares or any(b.endswith("/" + r) for r in rel)

    return keep
