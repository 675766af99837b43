"""Every name a package exports is what it claims to be (a stale ``__all__`` shipped in one of the
libraries we learn from; a module once shadowed the function ``retarget.transfer``)."""

import importlib
import inspect

import numpy as np
import pytest

from mocap.errors import SpecificationError

PACKAGES = ["mocap", "mocap.io", "mocap.markersets", "mocap.synth", "retarget", "retarget.ik",
            "retarget.calibration", "retarget.motion_transfer", "retarget.keyframes", "retarget.pipeline",
            "retarget.cli", "render"]

#: names exported as modules on purpose
MODULES = {("retarget", "metrics")} | {("mocap.io", m) for m in ("bvh", "c3d", "gltf", "gltf_read", "mot", "trc")}


def kind_of(name: str) -> str:
    """What a name's spelling promises: CONSTANT, Class, or function."""
    if name.isupper() or (name[:1].isupper() and "_" in name and name.upper() == name):
        return "constant"
    if name[:1].isupper():
        return "class"
    return "function"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_is_what_its_name_says(package):
    mod = importlib.import_module(package)
    assert getattr(mod, "__all__", None), f"{package} has no __all__"
    wrong = []
    for name in mod.__all__:
        value = getattr(mod, name)  # raises if the name is missing
        if (package, name) in MODULES:
            ok = inspect.ismodule(value)
        elif kind_of(name) == "class":
            ok = inspect.isclass(value)
        elif kind_of(name) == "function":
            ok = inspect.isfunction(value) or isinstance(value, type(np.add))
        else:
            ok = not inspect.ismodule(value) and not inspect.isfunction(value)
        if not ok:
            wrong.append(f"{name}: {type(value).__name__}")
    assert not wrong, f"{package}.__all__ names that are not what they claim: {wrong}"


def test_transfer_is_the_function_whatever_was_imported_first():
    import retarget.motion_transfer  # noqa: F401 - imported first on purpose
    from mocap import load_rig
    from mocap.motion import Motion
    from retarget import transfer

    assert inspect.isfunction(transfer)
    rig = load_rig("human")
    motion = Motion(rig.skeleton, np.zeros((3, rig.skeleton.n_dofs)), 30.0)
    with pytest.raises(SpecificationError, match="unknown rig"):
        transfer(motion, "no-such-rig")


def test_cli_help_lists_every_command_with_an_example():
    from retarget.cli import COMMAND_MODULES, build_parser

    parser = build_parser()
    text = parser.format_help()
    for name in COMMAND_MODULES:
        mod = importlib.import_module(name)
        assert mod.NAME in text
        sub = parser._subparsers._group_actions[0].choices[mod.NAME]
        assert "example" in (sub.description or "").lower(), f"{mod.NAME} --help shows no example"
