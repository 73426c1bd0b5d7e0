"""``drill-twin``: one command, several subcommands, one error boundary.

Each subcommand lives in its own module with ``register(subparsers)`` that adds a parser
whose ``func(args) -> int`` runs it. User mistakes raise :class:`DrillTwinError` (or an
argparse error) and end here as one ``error: ...`` line and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import DrillTwinError
from ..ros.args import OneLineParser

__all__ = ["main", "OneLineParser"]

_MODULES = ("demo", "simulate", "severity_map", "up", "record", "play", "bag", "calibrate", "view", "tune", "warm",
            "estimate")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="drill-twin", description="drill_twin: a ROS 2 digital twin of drill-string stick-slip")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in _MODULES:
        try:
            mod = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:  # a subcommand not built into this install
            if err.name != f"{__name__}.{name}":
                raise
            continue
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except DrillTwinError as err:
        sys.stderr.write(f"error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
