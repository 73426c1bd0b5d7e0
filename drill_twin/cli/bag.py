"""``drill-twin bag info BAG`` and ``drill-twin bag repair BAG``.

``info``: format, files, duration, start/end, and per topic its type, message count,
mean rate and duration (``--json`` for a machine-readable form). Reports damage
(a recording that was killed) without failing.
``repair``: rewrites a killed MCAP recording into a closed file and reconstructs its
``metadata.yaml``; an intact bag is left alone.
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register", "run_info", "run_repair"]


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from . import OneLineParser

    p = sub.add_parser("bag", help="inspect or repair a bag", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest="bag_command", metavar="ACTION", parser_class=OneLineParser)
    bsub.required = True
    pi = bsub.add_parser("info", help="topics, types, counts, rates, duration")
    pi.add_argument("bag", help="rosbag2 directory, .mcap file or ROS 1 .bag")
    pi.add_argument("--json", action="store_true", help="print JSON instead of text")
    pi.set_defaults(func=run_info)
    pr = bsub.add_parser("repair", help="make a killed MCAP recording whole (metadata.yaml, footer)")
    pr.add_argument("bag", help="rosbag2 MCAP directory or .mcap file")
    pr.set_defaults(func=run_repair)


def _info_dict(info: object) -> dict[str, object]:
    from ..io.bags import BagInfo

    assert isinstance(info, BagInfo)
    return {
        "path": str(info.path),
        "format": info.format,
        "files": [str(f) for f in info.files],
        "duration_s": info.duration_s,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "message_count": info.message_count,
        "damage": info.damage,
        "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "rate_hz": t.rate_hz,
                    "duration_s": t.duration_s, "numeric": t.numeric} for t in info.topics],
    }


def run_info(args: argparse.Namespace) -> int:
    from ..io.bags import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(_info_dict(info), indent=2) if args.json else format_info(info))
    return 0


def run_repair(args: argparse.Namespace) -> int:
    from ..io.bags import format_info, repair_bag

    res = repair_bag(args.bag)
    for a in res.actions:
        print(a)
    print(format_info(res.info))
    return 0
