"""A package's public names imported on first use (PEP 562), so that ``import package.sub`` and
``--help`` do not pay for every dependency of the whole package (CasADi, OpenGL, OpenCV)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_getattr"]


def lazy_getattr(package: str, exports: Mapping[str, str], namespace: dict[str, Any]) -> Callable[[str], Any]:
    """The module ``__getattr__`` of ``package``: ``exports`` maps a public name to the module defining it.

    A name mapped to the module ``f"{package}.{name}"`` is that module; every other name is looked up in
    its module. Once imported a name is stored in ``namespace`` (the package's ``globals()``), so it is a
    plain attribute from then on.
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        mod = importlib.import_module(module)
        value = mod if module == f"{package}.{name}" else getattr(mod, name)
        namespace[name] = value
        return value

    return __getattr__
