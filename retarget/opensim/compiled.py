"""CasADi functions compiled once to a shared library (gcc) and cached, with a fallback to CasADi's
virtual machine when no compiler is found.

The cache lives in ``$MOCAP_RETARGET_CACHE/osim`` (else ``~/.cache/mocap-retarget/osim``), one folder
per hash of the generated C source, so any change of the model or the problem makes a new library
and a stale one is never loaded. A library is compiled under a temporary name and renamed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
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


def compiled(function: ca.Function, *, compile: bool | None = None, log=None) -> tuple[ca.Function, bool]:
    """``(function ready to call, whether it is compiled)``.

    compile : True (require a compiler), False (never compile), None (compile when possible)
    log : callable taking a message, told about a compilation before it starts
    """
    if compile is False:
        return function, False
    cc = _compiler()
    if cc is None:
        if compile:
            raise RuntimeError("compiled IK functions were requested but no C compiler was found (set $CC)")
        return function, False
    with tempfile.TemporaryDirectory() as tmp:
        cname = "osim_ik.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        gen.add(function)
        gen.generate(tmp + os.sep)
        source = (Path(tmp) / cname).read_bytes()
        key = hashlib.sha256(source + " ".join(CFLAGS).encode()).hexdigest()[:20]
        folder = cache_root() / key
        lib = folder / f"osim_{key}.so"
        if not lib.exists():
            if log is not None:
                log(f"compiling the IK function into {folder} (once per model and marker set)")
            folder.mkdir(parents=True, exist_ok=True)
            tmp_lib = folder / f".tmp-{os.getpid()}-{lib.name}"
            proc = subprocess.run([cc, *CFLAGS, "-o", str(tmp_lib), str(Path(tmp) / cname), "-lm"],
                                  capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                tmp_lib.unlink(missing_ok=True)
                if compile:
                    raise RuntimeError(f"compiling the IK function failed: {proc.stderr.strip()[-2000:]}")
                return function, False
            os.replace(tmp_lib, lib)
    return ca.external(function.name(), str(lib)), True
