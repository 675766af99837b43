"""CasADi functions compiled once to a shared library (gcc) and cached, with a fallback to CasADi's
virtual machine when no compiler is found.

The cache lives in ``$MOCAP_RETARGET_CACHE/osim`` (else ``~/.cache/mocap-retarget/osim``), one folder
per hash of a description of everything the code depends on (every number of the model's kinematics,
the markers and tasks, CasADi's version, the flags), so a cached library is loaded without building
the expression graphs at all, and any change makes a new library. A library is compiled under a
temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

__all__ = ["cache_root", "compiled"]

#: Optimisation flags: -O1 compiles the large generated files several times faster than -O2/-O3
#: and runs them about as fast (the code is straight-line arithmetic).
CFLAGS = ("-O1", "-fPIC", "-shared", "-march=native")


def cache_root() -> Path:
    env = os.environ.get("MOCAP_RETARGET_CACHE")
    base = Path(env) if env else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mocap-retarget"
    return base / "osim"


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def compiled(build: Callable[[], ca.Function], key: str, name: str, *, compile: bool | None = None,
             build_library: bool = True, log=None) -> tuple[ca.Function, bool]:
    """``(function ready to call, whether it is compiled)``.

    build : makes the CasADi function (called only when the library is not cached, or without a compiler)
    key : a description of everything the generated code depends on (hashed with CasADi's version
        and the compiler flags into the cache folder's name)
    name : the function's name
    compile : True (require a compiler), False (never compile), None (compile when possible)
    build_library : with ``compile=None``, whether to compile a library that is not cached yet (False:
        use a cached one if there is one, else CasADi's virtual machine)
    log : callable taking a message, told about a compilation before it starts
    """
    if compile is False:
        return build(), False
    cc = _compiler()
    if cc is None:
        if compile:
            raise RuntimeError("compiled IK functions were requested but no C compiler was found (set $CC)")
        return build(), False
    version = str(getattr(ca, "__version__", ""))
    digest = hashlib.sha256("\n".join([key, version, *CFLAGS]).encode()).hexdigest()[:20]
    folder = cache_root() / digest
    lib = folder / f"osim_{digest}.so"
    if not lib.exists():
        if not build_library and not compile:
            return build(), False
        function = build()
        if log is not None:
            log(f"compiling the IK function into {folder} (once per model and marker set)")
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            cname = "osim_ik.c"
            gen = ca.CodeGenerator(cname, {"with_header": False})
            gen.add(function)
            gen.generate(tmp + os.sep)
            tmp_lib = Path(tmp) / lib.name
            proc = subprocess.run([cc, *CFLAGS, "-o", str(tmp_lib), str(Path(tmp) / cname), "-lm"],
                                  capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                if compile:
                    raise RuntimeError(f"compiling the IK function failed: {proc.stderr.strip()[-2000:]}")
                return function, False
            os.replace(tmp_lib, lib)
    return ca.external(name, str(lib)), True
