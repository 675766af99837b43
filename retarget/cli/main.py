"""The ``retarget`` command line: parses arguments, loads inputs, calls the library.

Each subcommand lives in its own module under :mod:`retarget.cli` and exposes ``NAME``, ``HELP``,
``DESCRIPTION``, ``add_arguments(parser)`` and ``run(args) -> int``. Heavy imports happen inside ``run``
so that ``retarget --help`` is instant.

Exit codes: 0 success, 1 the job ran but some of it failed (a batch with failed clips, a fit whose
frames exceed the thresholds with ``--strict``), 2 bad input (the message says what and where).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mocap.errors import MocapError

__all__ = ["COMMAND_MODULES", "build_parser", "main"]

#: Subcommand modules in the order ``--help`` lists them (the order of the pipeline).
COMMAND_MODULES = (
    "retarget.cli.demo",
    "retarget.cli.info",
    "retarget.cli.convert",
    "retarget.cli.synth",
    "retarget.cli.calibrate",
    "retarget.cli.fit",
    "retarget.cli.transfer",
    "retarget.cli.keys",
    "retarget.cli.render",
    "retarget.cli.batch",
)

EPILOG = """\
conventions: world frame right-handed, metres, Z up; angles in radians inside, degrees in BVH/MOT.
Every import prints the source units and up axis it converted from.

typical session:
  retarget demo -o demo_out                         # everything, on a synthetic capture
  retarget info capture.c3d                         # what a file holds
  retarget calibrate static.c3d -o subject.json     # fit the subject's skeleton
  retarget fit walk.c3d --subject subject.json -o walk.bvh --report walk_report.json
  retarget transfer walk.bvh --target game -o walk_game.bvh
  retarget render walk_game.bvh -o walk_game.mp4
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="retarget",
        description="Motion-capture retargeting: markers -> fitted skeleton -> your character -> preview video.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (importlib.import_module(name) for name in COMMAND_MODULES):
        p = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=module.DESCRIPTION,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


class _VersionAction(argparse.Action):
    """``--version``, looked up only when asked for (importlib.metadata costs ~60 ms on every start)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0,
                         help=help or "show program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")
        parser.exit()


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("mocap-retarget")
    except Exception:  # noqa: BLE001 - any failure means a source tree that is not installed
        return "0+unknown"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (tests call ``main([...])``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except MocapError as exc:
        print(f"retarget {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"retarget {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
