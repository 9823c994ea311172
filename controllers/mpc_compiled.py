"""Generated-C build of the MPC step function: CasADi code generation, gcc, a shared cache, ctypes.

The library is cached in ``$RACELAB_CACHE_DIR`` (default ``~/.cache/racelab/mpc``) under a name
keyed by a hash of everything that enters the generated code (the settings the caller passes,
the CasADi version, the compiler flags and the source of this package's MPC modules). It is
built in a temporary directory next to its final place and moved there with ``os.replace``, so
processes that build at the same time never load a half-written file; a cached library is
reused by every later process. A lock file next to it lets concurrent processes wait for one
build instead of each building.

How a call treats the GIL is the process's choice (``keep_gil``): released during the call
(``ctypes.CDLL``, the default), or kept (``ctypes.PyDLL``). A solve takes about 20 us. The live
server keeps it: releasing it would let a busy thread take it and make the race step wait up to
a switch interval (5 ms) to get it back, twice a step. A Dask worker releases it: its
communication thread must run beside the trials (keeping it made the Dask study 17-27 % slower
than local processes instead of 5-8 %).
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import logging
import os
import re
import shutil
import subprocess
import tempfile
import weakref
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)

FUNCTION = "racelab_mpc_step"
"""Name of the generated step function (one vector in, one vector out)."""
CFLAGS = ("-O3", "-shared", "-fPIC", "-DCASADI_MAX_NUM_THREADS=8")
"""gcc flags; CASADI_MAX_NUM_THREADS bounds the concurrent calls (threads) into one loaded library."""
BUILD_TIMEOUT_S = 600.0
"""Longest compile [s]."""

_ITER_GETTER = "racelab_mpc_iterations"
_CHECKED = "racelab_mpc_checked"
# One call for a solve and its acceptance test: the input check that MpcTracker.track makes on
# the interpreted path (the first n_check inputs, the parameters, all finite; else no solve), the
# step function, then the checks that MpcTracker._solve makes on the interpreted path (every
# output finite, the three convergence metrics at the end of the output <= tol:
# controllers.mpc.kkt_converged), then, when they pass, the solution, multipliers and all (the
# first n_guess outputs), copied into the input's warm-start slot.
# info: [n_out, n_guess, guess offset in the input, iterations (written), n_check].
# Returns -2 when an input is not finite (iterations 0), -1 when the step function fails, 0 when
# the checks fail, 1 when the solve is accepted.
_CHECKED_SOURCE = f"""
#include <math.h>
CASADI_SYMBOL_EXPORT int {_CHECKED}(const casadi_real** arg, casadi_real** res, casadi_int* iw,
                                  casadi_real* w, int mem, casadi_real tol, casadi_int* info) {{
  const casadi_real* in = arg[0];
  casadi_int n_out = info[0], i;
  for (i = 0; i < info[4]; ++i) if (!isfinite(in[i])) {{ info[3] = 0; return -2; }}
  int flag = {FUNCTION}(arg, res, iw, w, mem);
  info[3] = {_ITER_GETTER}();
  if (flag) return -1;
  const casadi_real* out = res[0];
  for (i = 0; i < n_out; ++i) if (!isfinite(out[i])) return 0;
  if (!(out[n_out - 3] <= tol && out[n_out - 2] <= tol && out[n_out - 1] <= tol)) return 0;
  casadi_real* guess = (casadi_real*)arg[0] + info[2];
  for (i = 0; i < info[1]; ++i) guess[i] = out[i];
  return 1;
}}
"""
_SOURCES = ("mpc.py", "mpc_compiled.py")
_KEEP_GIL = False


def keep_gil(keep: bool = True) -> None:
    """Whether the compiled libraries loaded from now on keep the GIL during a call (see above)."""
    global _KEEP_GIL
    _KEEP_GIL = keep


def load_shared(path: Path) -> ctypes.CDLL:
    """A compiled library, loaded to keep or release the GIL during its calls (``keep_gil``)."""
    return (ctypes.PyDLL if _KEEP_GIL else ctypes.CDLL)(str(path))


_METRICS = 3  # the output ends with (primal, stationarity, complementarity)


def cache_dir() -> Path:
    """Directory of the compiled solvers: $RACELAB_CACHE_DIR, else ~/.cache/racelab/mpc."""
    env = os.environ.get("RACELAB_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "racelab" / "mpc"


def _source_digest() -> bytes:
    """Hash of this package's MPC sources as imported: a process keeps using the library of the
    code it runs even when the files change under it (e.g. a checkout during a long sweep)."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in _SOURCES:  # a change of the formulation must never reuse an old library
        digest.update((here / name).read_bytes())
    return digest.digest()


_SOURCE_DIGEST = _source_digest()


def library_path(key: dict[str, Any], directory: Path | None = None) -> Path:
    """Cached library for the settings ``key`` (a JSON-ready dict) and the sources this process
    imported."""
    digest = hashlib.sha256()
    digest.update(
        json.dumps({"key": key, "casadi": ca.__version__, "cflags": CFLAGS}, sort_keys=True).encode()
    )
    digest.update(_SOURCE_DIGEST)
    return (directory or cache_dir()) / f"mpc_{digest.hexdigest()[:20]}.so"


def compile_library(
    source: str, path: Path, *, cflags: tuple[str, ...] = CFLAGS, timeout_s: float = BUILD_TIMEOUT_S
) -> None:
    """Compile C ``source`` with gcc into the shared library ``path``.

    Atomic: built in a temporary directory next to ``path``, then moved into place, so a process
    never loads a half-written file. RuntimeError if gcc is missing or fails.
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH")
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
        source_file = Path(tmp) / f"{path.stem}.c"
        source_file.write_text(source)
        target = Path(tmp) / path.name
        proc = subprocess.run(
            [gcc, *cflags, str(source_file), "-o", str(target), "-lm"],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"gcc failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
        os.replace(target, path)


def build(function: ca.Function, path: Path) -> None:
    """Generate C for ``function`` (plus an iteration counter), compile it and move it to ``path``."""
    if shutil.which("gcc") is None:
        raise RuntimeError("gcc not found on PATH")
    with tempfile.TemporaryDirectory(prefix="racelab-mpc-") as tmp:
        generator = ca.CodeGenerator("racelab_mpc.c", {"with_header": False})
        generator.add(function)
        generator.generate(tmp + os.sep)
        code = (Path(tmp) / "racelab_mpc.c").read_text()
    compile_library(_add_iteration_counter(code) + _CHECKED_SOURCE, path)


def _add_iteration_counter(code: str) -> str:
    """Expose the SQP iteration count, which the generated solver keeps in a local variable.

    Best effort: if this CasADi version's code has a different shape, the getter returns -1.
    """
    loop = code.find("/* MAIN OPTIMIZATION LOOP */")
    start = code.rfind("\nstatic int casadi_f", 0, loop)
    end = re.compile(r"\n  casadi_copy\(d_nlp\.z, \d+, d_nlp\.x\);").search(code, loop)
    getter = f"\nCASADI_SYMBOL_EXPORT casadi_int {_ITER_GETTER}(void) {{ return racelab_iter_count; }}\n"
    if loop < 0 or start < 0 or end is None or "iter_count" not in code[start:loop]:
        log.debug("generated SQP code not recognised; iterations will be reported as -1")
        return code + "\nstatic casadi_int racelab_iter_count = -1;" + getter
    code = code[: end.start()] + "\n  racelab_iter_count = iter_count;" + code[end.start() :]
    return code[:start] + "\nstatic casadi_int racelab_iter_count = -1;" + code[start:] + getter


class NativeFunction:
    """A loaded one-input, one-output generated function with preallocated buffers.

    Write the input to ``inp``, call ``call()``, read ``out``. Instances sharing a library share
    no state: each has its own buffers, and the solver checks out its memory per call.
    """

    def __init__(self, path: Path, *, n_in: int, n_out: int):
        lib = load_shared(path)
        if lib.racelab_mpc_casadi_int_size() != ctypes.sizeof(ctypes.c_longlong):
            raise RuntimeError("generated code uses an unexpected casadi_int size")
        int_p = ctypes.POINTER(ctypes.c_longlong)
        for suffix in ("sparsity_in", "sparsity_out"):
            getattr(lib, f"{FUNCTION}_{suffix}").restype = int_p
        sp_in, sp_out = (
            getattr(lib, f"{FUNCTION}_sparsity_in")(0),
            getattr(lib, f"{FUNCTION}_sparsity_out")(0),
        )
        if (sp_in[0], sp_in[1], sp_out[0], sp_out[1]) != (n_in, 1, n_out, 1):
            raise RuntimeError(f"cached library {path} does not match this problem's dimensions")
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, f"{FUNCTION}_work")(*(ctypes.byref(s) for s in sizes))
        sz_arg, sz_res, sz_iw, sz_w = (s.value for s in sizes)
        self.inp = np.zeros(n_in)
        self.out = np.zeros(n_out)
        self._iw = np.zeros(max(sz_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(sz_w, 1))
        self._arg = (ctypes.c_void_p * max(sz_arg, 1))()
        self._res = (ctypes.c_void_p * max(sz_res, 1))()
        self._arg[0] = self.inp.ctypes.data
        self._res[0] = self.out.ctypes.data
        getattr(lib, f"{FUNCTION}_incref")()
        mem = getattr(lib, f"{FUNCTION}_checkout")()
        if mem < 0:
            getattr(lib, f"{FUNCTION}_decref")()
            raise RuntimeError("no free memory slot in the generated solver (too many trackers alive)")
        self._finalizer = weakref.finalize(self, _release, lib, mem)
        self._fn = getattr(lib, FUNCTION)
        self._fn.restype = ctypes.c_int
        self._args = (
            self._arg,
            self._res,
            ctypes.c_void_p(self._iw.ctypes.data),
            ctypes.c_void_p(self._w.ctypes.data),
            ctypes.c_int(mem),
        )
        self._iterations = getattr(lib, _ITER_GETTER)
        self._iterations.restype = ctypes.c_longlong
        self._checked = getattr(lib, _CHECKED)
        self._checked.restype = ctypes.c_int
        self._info = np.array([n_out, 0, 0, -1, 0], dtype=np.int64)
        self._checked_args = self._args + (ctypes.c_double(0.0), ctypes.c_void_p(self._info.ctypes.data))
        self.path = path

    def configure_check(self, *, tolerance: float, guess_offset: int, n_guess: int, n_check: int = 0) -> None:
        """Set what ``checked_call`` accepts (metrics <= tolerance), where it copies the first
        ``n_guess`` outputs of an accepted solve (``inp[guess_offset:]``) and how many leading
        inputs must be finite for it to solve at all (``n_check``)."""
        if not 0 <= guess_offset <= len(self.inp) - n_guess or n_guess > len(self.out) - _METRICS:
            raise ValueError("warm-start slot out of range")
        if not 0 <= n_check <= len(self.inp):
            raise ValueError("checked inputs out of range")
        self._info[1], self._info[2], self._info[4] = n_guess, guess_offset, n_check
        self._checked_args = self._args + (
            ctypes.c_double(tolerance),
            ctypes.c_void_p(self._info.ctypes.data),
        )

    def checked_call(self) -> tuple[bool | None, int]:
        """The input check, ``call()``, the acceptance test and the warm-start copy, in C:
        (accepted, SQP iterations), accepted None when an input was not finite (nothing solved);
        raises RuntimeError on a nonzero return code of the step function."""
        code = self._checked(*self._checked_args)
        if code == -2:
            return None, 0
        if code < 0:
            raise RuntimeError(f"{FUNCTION} returned an error")
        return code == 1, int(self._info[3])

    def call(self) -> None:
        """Evaluate ``out`` from ``inp``; raises RuntimeError on a nonzero return code."""
        if self._fn(*self._args):
            raise RuntimeError(f"{FUNCTION} returned an error")

    def iterations(self) -> int:
        """SQP iterations of the last call into this library in this process (-1 if unknown)."""
        return int(self._iterations())


def _release(lib: ctypes.CDLL, mem: int) -> None:
    getattr(lib, f"{FUNCTION}_release")(mem)
    getattr(lib, f"{FUNCTION}_decref")()


def load(function: ca.Function, key: dict[str, Any], *, n_in: int, n_out: int) -> NativeFunction:
    """The compiled ``function`` for the settings ``key``, from the cache or built now.

    Where ``fcntl`` exists, a lock file makes a second process wait for the first one's build
    instead of repeating it (correctness does not depend on it: ``build`` is atomic anyway).
    """
    path = library_path(key)
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        with build_lock(path.with_suffix(".lock")):
            if not path.exists():
                log.info("building the MPC solver in C: %s", path)
                build(function, path)
    return NativeFunction(path, n_in=n_in, n_out=n_out)


@contextlib.contextmanager
def build_lock(lock_path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``lock_path`` (where ``fcntl`` exists) while building."""
    try:
        import fcntl
    except ImportError:  # not POSIX: builds may be repeated, never corrupted
        yield
        return
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
