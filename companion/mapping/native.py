"""The compiled grid search (native/gridpath.c), built on first use with the C compiler.

The library is compiled into ``build/native/`` next to the repository (or ``$VEG_BUILD_DIR``)
under a name that carries a hash of the source, so an edited source is rebuilt and a stale
library is never loaded. Nothing is downloaded; without a C compiler the error says so.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from functools import cache
from pathlib import Path

from companion.errors import VegError

SOURCE = Path(__file__).with_name("native") / "gridpath.c"


class HeapEntry(ctypes.Structure):
    """One binary-heap entry of the C search (key, cell index)."""

    _fields_ = [("key", ctypes.c_double), ("idx", ctypes.c_int32)]


def _build_dir() -> Path:
    env = os.environ.get("VEG_BUILD_DIR")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "build" / "native"


@cache
def library() -> ctypes.CDLL:
    """Load (building first if needed) the grid-search library."""
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:12]
    out = _build_dir() / f"libgridpath-{digest}.so"
    if not out.exists():
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
        if cc is None:
            raise VegError("grid planner: no C compiler (cc) to build native/gridpath.c; "
                           "install gcc (`./run bootstrap` does)")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}.tmp")
        r = subprocess.run([cc, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-shared",
                            "-fPIC", "-o", str(tmp), str(SOURCE), "-lm"],
                           capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise VegError(f"grid planner: building {SOURCE} failed:\n{r.stderr.strip()}")
        tmp.replace(out)  # atomic: a concurrent build never loads half a file
    lib = ctypes.CDLL(str(out))
    f = lib.gridpath_search
    f.restype = ctypes.c_double
    f.argtypes = [ctypes.c_void_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_int32,
                  ctypes.c_int32, ctypes.c_int32, ctypes.c_int32, ctypes.c_void_p,
                  ctypes.c_void_p,
                  ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64,
                  ctypes.POINTER(ctypes.c_int64)]
    return lib
