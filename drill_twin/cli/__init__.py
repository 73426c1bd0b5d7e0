"""``drill-twin``: one command, several subcommands, one error boundary.

Each subcommand lives in its own module with ``register(subparsers)`` that adds a parser
whose ``func(args) -> int`` runs it. User mistakes raise :class:`DrillTwinError` (or an
argparse error) and end here as one ``error: ...`` line and exit code 2.

A command line that names its subcommand imports only that subcommand's module (``drill-twin
view --help`` or a mistyped option answers in a tenth of a second, not after importing the
kernels, SciPy and rclpy for every other subcommand); ``drill-twin --help``, no command or an
unknown one build the whole parser, so its list and its errors name every subcommand.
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


_COMMANDS = {name.replace("_", "-"): name for name in _MODULES}  # the subcommand each module registers


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``drill-twin`` parser: every subcommand, or only ``only``'s (a subcommand's name) when it is built
    into this install."""
    parser = OneLineParser(prog="drill-twin", description="drill_twin: a ROS 2 digital twin of drill-string stick-slip")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    names = (_COMMANDS[only],) if only in _COMMANDS else _MODULES
    for name in names:
        try:
            mod = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:  # a subcommand not built into this install
            if err.name != f"{__name__}.{name}":
                raise
            if only is not None:
                return build_parser()
            continue
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv else None)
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
