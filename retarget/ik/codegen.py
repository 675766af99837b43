"""Compiling CasADi functions to C with gcc, and the disk cache of compiled libraries.

The generated code depends only on the structure of a skeleton and marker set (topology, DOF kinds and
axes, rest rotations, which joint each marker rides on), never on lengths or offsets: those are inputs.
:func:`structure_key` hashes that structure; a calibrated subject of a known rig reuses the library.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton

__all__ = ["CFLAGS", "CODE_VERSION", "CompiledFunctions", "cache_dir", "compile_functions", "find_compiler",
           "skeleton_structure_key", "structure_key"]

#: Bumped whenever the generated functions change meaning, so stale cached libraries are not used.
CODE_VERSION = "ik-7"

#: Compiler flags. -O1 compiles the ~35k-instruction step function in 5–15 s; -O2 took minutes on such
#: straight-line code (gcc's register allocation) for < 10 % (measured on an earlier, larger step:
#: 22.6 vs 24.8 µs per call); -O0 compiles in seconds but runs 3× slower.
CFLAGS = ("-O1", "-fPIC", "-shared")



def structure_key(marker_set: MarkerSet, *extra: str) -> str:
    """Hash of everything the generated code depends on (not the offsets, which are inputs)."""
    return skeleton_structure_key(marker_set.skeleton, [int(j) for j in marker_set.joints], *extra)


def skeleton_structure_key(sk: Skeleton, points: list[int], *extra: str) -> str:
    """Hash of a skeleton's structure (topology, DOF kinds and axes, rest rotations) and the joints
    that ``points`` (markers, contact points) ride on, with ``extra`` strings naming the functions."""
    desc = {
        "version": CODE_VERSION,
        "casadi": ca.CasadiMeta.version(),
        "cflags": list(CFLAGS),
        "parents": [int(p) for p in sk.parents],
        "rest": np.round(sk.rest_rotations, 15).tolist(),
        "dofs": [[int(sk.dof_joint[i]), bool(sk.dof_is_rotation[i]), [float(v) for v in sk.dof_axis[i]]]
                 for i in range(sk.n_dofs)],
        "markers": [int(j) for j in points],
        "extra": list(extra),
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:20]


def cache_dir() -> Path:
    """Where compiled libraries live: ``$MOCAP_RETARGET_CACHE``, else ``$XDG_CACHE_HOME/mocap-retarget``,
    else ``~/.cache/mocap-retarget``."""
    env = os.environ.get("MOCAP_RETARGET_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "mocap-retarget"


def find_compiler() -> str | None:
    """A C compiler (``$CC``, else ``gcc``, else ``cc``) or None."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


class CompiledFunctions(NamedTuple):
    """Functions ready to call, and how they are evaluated.

    functions : dict name -> casadi.Function (an ``external`` from the compiled library, or the
        original SX function on CasADi's virtual machine when there is no compiler)
    compiled : bool
    library : Path or None
    seconds : float, time spent generating and compiling now (0 when the cache had the library)
    note : str, why the functions are not compiled ("" when they are)
    """

    functions: dict
    compiled: bool
    library: Path | None
    seconds: float
    note: str = ""


def compile_functions(functions, key: str, *, names: list[str] | None = None, compile: bool | None = None,
                      directory: Path | None = None, log=None) -> CompiledFunctions:
    """Generate C for ``functions``, compile it once into ``directory/key/`` and load it.

    ``functions`` is a list of :class:`casadi.Function`, or a callable returning one (with their
    ``names`` given), so that a cached library is loaded without building the graphs at all.
    ``compile=None`` compiles when a compiler is found and falls back to CasADi's virtual machine
    otherwise (or when compilation fails); ``True`` requires compiled code; ``False`` never compiles.
    The library is built under a temporary name and renamed, so concurrent processes never load a
    half-written file. ``log`` (a callable taking a string) hears about a compilation before it starts.
    """


    built: list[ca.Function] | None = None if callable(functions) else list(functions)
    if names is None:
        if built is None:
            raise ValueError("give the names of the functions a builder returns")
        names = [f.name() for f in built]

    def get() -> list[ca.Function]:
        nonlocal built
        if built is None:
            built = list(functions())
        return built

    def on_vm(note: str) -> CompiledFunctions:
        return CompiledFunctions({f.name(): f for f in get()}, False, None, 0.0, note)

    if compile is False:
        return on_vm("compilation switched off")
    cc = find_compiler()
    folder = (directory or cache_dir()) / key
    lib = folder / f"ik_{key}.so"
    t0 = time.perf_counter()
    if not lib.exists():
        if cc is None:
            if compile:
                raise SpecificationError("compiled IK functions were requested but no C compiler was found "
                                         "(set $CC or install gcc)")
            return on_vm("no C compiler found")
        if log is not None:
            log(f"compiling the IK functions for this skeleton structure into {folder} (once; ~10 s)")
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                cname = f"ik_{key}.c"
                gen = ca.CodeGenerator(cname, {"with_header": False})
                for f in get():
                    gen.add(f)
                gen.generate(tmp + os.sep)
                tmp_lib = Path(tmp) / lib.name
                proc = subprocess.run([cc, *CFLAGS, "-o", str(tmp_lib), str(Path(tmp) / cname), "-lm"],
                                      capture_output=True, text=True, check=False)
                if proc.returncode != 0:
                    raise RuntimeError(proc.stderr.strip()[-2000:])
                shutil.copy(Path(tmp) / cname, folder / cname)
                os.replace(tmp_lib, lib)
        except (OSError, RuntimeError) as exc:
            if compile:
                raise SpecificationError(f"compiling the IK functions failed: {exc}") from None
            return on_vm(f"compilation failed: {exc}")
    seconds = time.perf_counter() - t0
    loaded = {name: ca.external(name, str(lib)) for name in names}
    return CompiledFunctions(loaded, True, lib, seconds)
