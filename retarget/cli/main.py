"""The ``retarget`` command line: parses arguments, loads inputs, calls the library.

Each subcommand lives in its own module under :mod:`retarget.cli` and exposes ``NAME``, ``HELP``,
``DESCRIPTION``, ``add_arguments(parser)`` and ``run(args) -> int``. Heavy imports happen inside ``run``
so that ``retarget --help`` is instant.

Exit codes: 0 success, 1 the job ran but some of it failed (a batch with failed clips, a fit whose
frames exceed the thresholds with ``--strict``), 2 bad input or an output that cannot be written (the
message says what and where; no traceback), 141 when the reader of stdout went away (``| head``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence

from mocap.atomic import write_failure_text
from mocap.errors import MocapError, MocapWarning

__all__ = ["COMMAND_MODULES", "build_parser", "main", "write_failure"]

#: Subcommand modules in the order ``--help`` lists them (the order of the pipeline).
COMMAND_MODULES = (
    "retarget.cli.demo",
    "retarget.cli.info",
    "retarget.cli.convert",
    "retarget.cli.synth",
    "retarget.cli.clean",
    "retarget.cli.calibrate",
    "retarget.cli.fit",
    "retarget.cli.transfer",
    "retarget.cli.keys",
    "retarget.cli.render",
    "retarget.cli.batch",
    "retarget.cli.view",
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


def write_failure(command: str, exc: OSError) -> str:
    """The one line printed for an OS error while a command writes its outputs.

    The readers turn their own OS errors into :class:`~mocap.errors.FormatError`, so an ``OSError``
    reaching :func:`main` comes from writing; :mod:`mocap.atomic` names the output in ``filename``.
    """
    return f"retarget {command}: error: {write_failure_text(exc)}; nothing was left in its place"


def _stdout_gone() -> int:
    """The reader of stdout went away (``retarget info --json | head``): stop quietly, like other tools.

    Python would print a BrokenPipeError traceback while flushing stdout at exit; pointing stdout at
    /dev/null first makes that flush harmless. 141 is what a shell reports for SIGPIPE.
    """
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), sys.stdout.fileno())
    return 141


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code (tests call ``main([...])``).

    Exit 2 for bad input (a :class:`~mocap.errors.MocapError`) and for outputs that cannot be written
    (a full disk, a directory in the way, no permission): one line, no traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        with warnings.catch_warnings():
            # the project's warnings (a file read although its counts disagree, data that contradict the
            # stated up axis or unit) are for the user: one line each on stderr, every time
            warnings.simplefilter("always", MocapWarning)
            warnings.showwarning = _warning_printer(args.command)
            code = int(args._run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler, not at interpreter exit
        return code
    except MocapError as exc:
        print(f"retarget {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return _stdout_gone()
    except OSError as exc:
        print(write_failure(args.command, exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"retarget {args.command}: interrupted", file=sys.stderr)
        return 130


def _warning_printer(command: str):
    """A ``warnings.showwarning`` that prints the project's warnings as ``retarget CMD: warning: …``."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, MocapWarning):
            print(f"retarget {command}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    return show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
