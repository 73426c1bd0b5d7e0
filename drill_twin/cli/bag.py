"""``drill-twin bag info BAG`` and ``drill-twin bag repair BAG``.

``info``: format, files, duration, start/end, and per topic its type, message count,
mean rate and duration (``--json`` for a machine-readable form). Reports damage
(a recording that was killed) without failing.
``repair``: rewrites a killed MCAP recording into a closed file and reconstructs its
``metadata.yaml``; an intact bag is left alone.
``export``/``import``: numeric topics to and from a wide CSV (see :mod:`drill_twin.io.csvlog`).
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register", "run_info", "run_repair", "run_export", "run_import"]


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
    pe = bsub.add_parser("export", help="numeric topics to a wide CSV (t_ns, one column per topic)")
    pe.add_argument("bag", help="any bag the reader reads")
    pe.add_argument("--out", "-o", required=True, help="CSV file to create")
    pe.add_argument("--topics", nargs="+", default=None, metavar="TOPIC", help="default: every numeric topic")
    pe.set_defaults(func=run_export)
    pm = bsub.add_parser("import", help="a field log (LAS 2.0, WITSML 1.4.1.1, DLIS or CSV) to a rosbag2 MCAP bag",
                         description="Each curve or column becomes a Float64 topic; the format is chosen by the "
                                     "file's content. Nulls (the file's own, -999.25, -9999, empty cells) are dropped "
                                     "and counted; the units the file states are recorded with the topics "
                                     "(calibrate uses them); a time that goes backwards is refused.")
    pm.add_argument("csv", metavar="FILE", help="LAS, WITSML, DLIS or CSV file (a CSV needs a header row)")
    pm.add_argument("--out", "-o", required=True, help="bag directory to create")
    pm.add_argument("--format", choices=("auto", "las", "witsml", "dlis", "csv"), default="auto",
                    help="the file's format (default: by its content)")
    pm.add_argument("--time-column", default=None, help="CSV: header of the time column (default: the first)")
    pm.add_argument("--time-unit", choices=("s", "ms", "us", "ns"), default=None,
                    help="unit of numeric times (default: the file's, e.g. a units row or a LAS index unit, else s)")
    pm.add_argument("--t0-ns", type=int, default=0, help="add this to every time [ns] (e.g. the log's start)")
    pm.add_argument("--rename", action="append", default=[], metavar="OLD=NEW",
                    help="name column or mnemonic OLD's topic NEW (repeatable), e.g. 'Bit Speed [rpm]=dmm/bit_speed' "
                         "or 'RPM=dmm/bit_speed'; other names that are not topic names are sanitised "
                         "(Bit Speed [rpm] -> bit_speed_rpm)")
    pm.add_argument("--null", action="append", default=None, metavar="V", type=float,
                    help="a value that means 'no sample' (repeatable; replaces the default -999.25 and -9999; the "
                         "file's own null value and empty cells always count)")
    pm.add_argument("--delimiter", default=None, metavar="C",
                    help="CSV: cell delimiter (default: ',' or, by the header, ';' or tab; ';' with --decimal ,); "
                         "'tab' for a tab")
    pm.add_argument("--decimal", choices=(".", ","), default=".", help="CSV: decimal mark (default .)")
    pm.add_argument("--units-row", action="store_true", default=None,
                    help="CSV: the second row holds units (default: detected when none of its cells is a number)")
    pm.add_argument("--log", default=None, metavar="NAME",
                    help="WITSML: the log to import, by name or uid (default: the first)")
    pm.add_argument("--frame", default=None, metavar="NAME",
                    help="DLIS: the frame to import (default: the first time-indexed one)")
    pm.set_defaults(func=run_import)


def _info_dict(info: object) -> dict[str, object]:
    from ..io.bags import BagInfo
    from ..io.units import topic_units

    assert isinstance(info, BagInfo)
    units = topic_units(info.path)
    return {
        "path": str(info.path),
        "format": info.format,
        "files": [str(f) for f in info.files],
        "duration_s": info.duration_s,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "message_count": info.message_count,
        "damage": info.damage,
        "warnings": list(info.warnings),
        "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "rate_hz": t.rate_hz,
                    "duration_s": t.duration_s, "numeric": t.numeric, "unit": units.get(t.name, "")}
                   for t in info.topics],
    }


def run_info(args: argparse.Namespace) -> int:
    from ..io.bags import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(_info_dict(info), indent=2) if args.json else format_info(info))
    _warn(info)
    return 0


def _warn(info: object) -> None:
    import sys

    for w in getattr(info, "warnings", ()):
        sys.stderr.write(f"warning: {w}\n")


def run_repair(args: argparse.Namespace) -> int:
    from ..io.bags import format_info, repair_bag

    res = repair_bag(args.bag)
    for a in res.actions:
        print(a)
    print(format_info(res.info))
    _warn(res.info)
    return 0


def run_export(args: argparse.Namespace) -> int:
    from ..io.csvlog import export_csv
    from .common import check_out_file, check_ros_name

    for t in args.topics or ():
        check_ros_name("--topics", t)
    check_out_file(args.out, "--out", overwrite=False)

    n = export_csv(args.bag, args.out, args.topics)
    print(f"wrote {n} rows to {args.out}")
    return 0


def run_import(args: argparse.Namespace) -> int:
    from ..errors import BagError
    from ..io.bags import bag_info, format_info
    from ..io.fieldimport import import_log, sniff_format

    rename: dict[str, str] = {}
    for r in args.rename:
        old, sep, new = r.partition("=")
        if not sep or not old.strip() or not new.strip():
            raise BagError(f"--rename {r!r}: give OLD=NEW, e.g. --rename 'Bit Speed [rpm]=dmm/bit_speed'")
        if old.strip() in rename:
            raise BagError(f"--rename: column {old.strip()!r} renamed twice")
        rename[old.strip()] = new.strip()
    delimiter = "\t" if args.delimiter in ("tab", "\\t") else args.delimiter
    csv_opts = {"time_column": args.time_column, "delimiter": delimiter, "decimal": args.decimal,
                "units_row": args.units_row}
    kind = sniff_format(args.csv) if args.format == "auto" else args.format
    if kind != "csv":
        given = [f"--{k.replace('_', '-')}" for k, v in csv_opts.items() if v not in (None, ".")]
        if given:
            raise BagError(f"{', '.join(given)}: only for CSV files; {args.csv} is {kind.upper()}")
        csv_opts = {}
    for flag, value, fmt in (("--log", args.log, "witsml"), ("--frame", args.frame, "dlis")):
        if value is not None and kind != fmt:
            raise BagError(f"{flag}: only for {fmt.upper()} files; {args.csv} is {kind.upper()}")
    csv_opts.update({k: v for k, v in (("log", args.log), ("frame", args.frame)) if v is not None})
    report: list[str] = []
    bag = import_log(args.csv, args.out, fmt=args.format, rename=rename, nulls=args.null, t0_ns=args.t0_ns,
                     report=report, time_unit=args.time_unit, **csv_opts)
    for line in report:
        print(line)
    print(format_info(bag_info(bag)))
    return 0
