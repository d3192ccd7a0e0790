"""``kick bag info PATH`` and ``kick bag recover PATH``.

:func:`register` adds the ``bag`` command to the ``kick`` parser; each subcommand's
``func`` returns the exit status (0 ok, 2 bad input, with one line on stderr naming the
problem). ``python -m kick_ros.cli.bag ...`` runs the same commands on their own.
"""
from __future__ import annotations

import argparse
import sys
from typing import Any, Callable, List, Optional

__all__ = ["register", "main"]


def _fail(exc: BaseException) -> int:
    print(f"kick bag: error: {exc}", file=sys.stderr)
    return 2


def _guard(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        from kick_ros.core.errors import KickError
        try:
            return fn(args)
        except KickError as exc:
            return _fail(exc)
        except ImportError as exc:
            return _fail(f"bag support is not installed ({exc}); pip install 'kick_ros[bag]'")
    run.__doc__ = fn.__doc__
    return run


@_guard
def _info(args: argparse.Namespace) -> int:
    """Print topics, types, counts and duration of a bag."""
    from kick_ros.bag import bag_info, format_info
    print(format_info(bag_info(args.path)))
    return 0


@_guard
def _recover(args: argparse.Namespace) -> int:
    """Make a bag cut off by a crash complete and readable again."""
    from kick_ros.bag import recover_bag
    report = recover_bag(args.path)
    if report.status == "complete":
        print(f"{report.mcap_path}: already complete ({report.message_count} messages); "
              "nothing to do")
        return 0
    counts = ", ".join(f"{t}: {n}" for t, n in report.counts.items()) or "no topics"
    print(f"{report.mcap_path}: recovered ({report.problem})")
    for change in report.changes:
        print(f"  {change}")
    print(f"  now: {report.message_count} messages, duration {report.duration_ns / 1e9:.6f} s;"
          f" {counts}")
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``bag info`` and ``bag recover`` to the ``kick`` subcommands.

    Args:
        subparsers: the object returned by ``ArgumentParser.add_subparsers()``.
    """
    bag = subparsers.add_parser("bag", help="inspect or recover rosbag2 MCAP bags",
                                description="Inspect or recover rosbag2 MCAP bags.")
    sub = bag.add_subparsers(dest="bag_command", metavar="{info,recover}")
    sub.required = True
    info = sub.add_parser("info", help="topics, types, counts, duration (like ros2 bag info)")
    info.add_argument("path", help="bag folder or .mcap file")
    info.set_defaults(func=_info)
    recover = sub.add_parser("recover", help="complete a bag cut off by a crash, in place")
    recover.add_argument("path", help="bag folder or .mcap file")
    recover.set_defaults(func=_recover)
    return bag


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``bag ...`` standalone: ``python -m kick_ros.cli.bag info PATH``."""
    parser = _Parser(prog="kick")
    register(parser.add_subparsers(dest="command", required=True, parser_class=_Parser))
    args = parser.parse_args(["bag", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
