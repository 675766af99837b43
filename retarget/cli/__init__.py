"""The ``retarget`` command line: :func:`main` (in :mod:`retarget.cli.main`), one module per command,
shared argument types in :mod:`retarget.cli.options`. Commands parse, load, call the library, print."""

from retarget.cli.main import COMMAND_MODULES, build_parser, main

__all__ = ["COMMAND_MODULES", "build_parser", "main"]
