"""Every name a package exports exists (a stale ``__all__`` shipped in one of the libraries we learn from)."""

import importlib

import pytest


@pytest.mark.parametrize("package", ["mocap", "retarget", "render"])
def test_all_names_exist(package):
    mod = importlib.import_module(package)
    missing = [n for n in getattr(mod, "__all__", []) if not hasattr(mod, n)]
    assert not missing, f"{package}.__all__ names missing: {missing}"
    assert getattr(mod, "__all__", None), f"{package} has no __all__"


def test_cli_help_lists_every_available_command(capsys):
    from retarget.cli import COMMAND_MODULES, build_parser

    parser = build_parser()
    text = parser.format_help()
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError:
            continue
        assert mod.NAME in text
        sub = parser._subparsers._group_actions[0].choices[mod.NAME]
        assert "example" in (sub.description or "").lower(), f"{mod.NAME} --help shows no example"
