"""The ``kick`` command: offline work with the science core (no ROS needed for most verbs)."""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

from ..core.errors import KickError

#: Modules that add a verb each: every one defines ``register(subparsers)``.
VERBS = (
    "kick_ros.cli.simulate",
    "kick_ros.cli.optimize",
    "kick_ros.cli.sweep",
    "kick_ros.cli.bag",
    "kick_ros.cli.run",
    "kick_ros.cli.plot",
    "kick_ros.cli.report",
)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kick", description=__doc__)
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB",
                                parser_class=_Parser)
    for name in VERBS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a verb not installed in this build
                continue
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KickError as exc:
        sys.stderr.write(f"kick {args.verb}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"kick {args.verb}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
