"""Compiled record loops for the grey-box engine: the SX step and output functions of
:mod:`heli_id.fitting.sensitivity` generated as C by CasADi, a plain C loop over the samples
around them, compiled once with the system's C compiler and cached on disk; called through
ctypes. Without a compiler (or with ``HELI_ID_NO_COMPILE=1``) the same functions run in
CasADi's virtual machine: identical numbers, several times slower on long records.

Cache: ``$HELI_ID_CACHE``, else ``$XDG_CACHE_HOME/heli-id``, else ``~/.cache/heli-id``, in a
folder per CasADi version. A library's name is the sha256 of what it is made of (the
functions' serialized expression graphs, the loop's C source, the compiler and its flags, the
CasADi version and the machine): a changed model is a new library, an unchanged one is never
compiled twice. A build happens in a private temporary folder and the finished library is
moved into place atomically, so that processes of a parallel batch never load a half-written
file. An unwritable cache folder only means the library lives for this process.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

FLAGS = ("-O1", "-fPIC", "-shared")   # -O2 is no faster on these loops, and slower to build

_LOOP = r"""
CASADI_SYMBOL_EXPORT int heli_loop(const casadi_real* x0, const casadi_real* U,
                                   const casadi_real* p, long long N,
                                   casadi_real* Y, casadi_real* dY, casadi_real* xend) {
  const casadi_real* arg[%(sz_arg)d];
  casadi_real* res[%(sz_res)d];
  casadi_int iw[%(sz_iw)d + 1];
  casadi_real w[%(sz_w)d + 1];
  casadi_real x[%(nx)d], xn[%(nx)d];
  long long k;
  int i;
  for (i = 0; i < %(nx)d; ++i) x[i] = x0[i];
  for (k = 0; k < N; ++k) {
    arg[0] = x; arg[1] = U + k * %(nu)d; arg[2] = p;
    res[0] = Y + k * %(ny)d; res[1] = %(dy_res)s;
    if (%(out)s(arg, res, iw, w, 0)) return 1;
    if (k + 1 < N || xend) {
      res[0] = xn; res[1] = 0;
      if (%(step)s(arg, res, iw, w, 0)) return 1;
      for (i = 0; i < %(nx)d; ++i) x[i] = xn[i];
    }
  }
  if (xend) for (i = 0; i < %(nx)d; ++i) xend[i] = x[i];
  return 0;
}
"""


def cache_dir() -> str:
    import casadi as ca

    root = os.environ.get("HELI_ID_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "heli-id")
    return os.path.join(root, f"kernels-casadi{ca.__version__}")


def find_compiler() -> str | None:
    if os.environ.get("HELI_ID_NO_COMPILE"):
        return None
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return shutil.which(cc)
    return None


def _key(funcs, source: str, cc: str) -> str:
    import casadi as ca

    h = hashlib.sha256()
    for f in funcs:
        h.update(f.name().encode())
        h.update(f.serialize().encode())
    h.update(source.encode())
    h.update(" ".join([cc, *FLAGS]).encode())
    h.update(f"{ca.__version__}|{platform.machine()}|{sys.platform}".encode())
    return h.hexdigest()[:32]


def _build(funcs, source: str) -> str | None:
    """The path of a shared library holding ``funcs`` and ``source``, built once; None when
    no compiler is there or the build fails."""
    import casadi as ca

    cc = find_compiler()
    if cc is None:
        return None
    key = _key(funcs, source, cc)
    folder = cache_dir()
    target = os.path.join(folder, f"k_{key}.so")
    if os.path.exists(target):
        return target
    try:
        os.makedirs(folder, exist_ok=True)
        parent = folder if os.access(folder, os.W_OK) else None
    except OSError:
        parent = None
    tmp = tempfile.mkdtemp(prefix="build_", dir=parent)
    cg = ca.CodeGenerator(f"k_{key}.c", {"with_header": False})
    for f in funcs:
        cg.add(f)
    cg.generate(tmp + os.sep)
    src = os.path.join(tmp, f"k_{key}.c")
    with open(src, "a") as fh:
        fh.write("\n" + source)
    so = os.path.join(tmp, f"k_{key}.so")
    r = subprocess.run([cc, *FLAGS, src, "-o", so, "-lm"], capture_output=True, text=True)
    if r.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        return None
    if parent is None:
        return so                       # this process only (the folder is not writable)
    os.replace(so, target)
    shutil.rmtree(tmp, ignore_errors=True)
    return target


class _Loop:
    """(x0, U (nu×N), p) -> (Y (ny×N), dY (ndy×N) or None[, x after N steps]): the compiled
    loop."""

    def __init__(self, lib: str, nx: int, nu: int, ny: int, ndy: int, end: bool, sens: bool):
        self._f = ctypes.CDLL(lib).heli_loop
        dp = ctypes.POINTER(ctypes.c_double)
        self._f.argtypes = [dp, dp, dp, ctypes.c_longlong, dp, dp, dp]
        self._f.restype = ctypes.c_int
        self.dp, self.nx, self.nu, self.ny, self.ndy, self.end = dp, nx, nu, ny, ndy, end
        self.sens = sens

    def __call__(self, x0, U, p):
        def ptr(a):
            return a.ctypes.data_as(self.dp)
        x0 = np.ascontiguousarray(np.asarray(x0, float).ravel())
        Uc = np.ascontiguousarray(np.asarray(U, float).T)       # N×nu rows = columns of U
        p = np.ascontiguousarray(np.asarray(p, float).ravel())
        N = Uc.shape[0]
        Y = np.empty((N, self.ny))
        dY = np.empty((N, max(self.ndy, 1)))
        xe = np.empty(self.nx) if self.end else None
        if self._f(ptr(x0), ptr(Uc), ptr(p), N, ptr(Y), ptr(dY),
                   ptr(xe) if self.end else None):
            raise RuntimeError("the compiled record loop failed")
        out = (Y.T, dY.T if self.ndy else (np.zeros((0, N)) if self.sens else None))
        return out + (xe,) if self.end else out


def _vm_loop(step, out, nx: int, nu: int, npar: int, N: int, sens: bool, end: bool):
    """The same loop as a CasADi (virtual machine) Function, p passed once."""
    import casadi as ca

    x0 = ca.MX.sym("x0", nx)
    U = ca.MX.sym("U", nu, N)
    p = ca.MX.sym("p", npar)
    X = step.mapaccum("acc", N)(x0, U, ca.repmat(p, 1, N))
    outs = out.map(N)(ca.horzcat(x0, X[:, :-1]), U, ca.repmat(p, 1, N))
    outs = list(outs) if sens else [outs, ca.MX.zeros(0, N)]
    f = ca.Function("record_loop", [x0, U, p], outs + ([X[:, -1]] if end else []))

    def call(x0v, Uv, pv):
        res = [np.array(v) for v in f(x0v, Uv, pv)]
        res[1] = res[1] if sens else None
        if end:
            res[2] = res[2].ravel()
        return tuple(res) if end else (res[0], res[1])
    return call


def record_loop(step, out, nx: int, nu: int, npar: int, N: int, sens: bool,
                end: bool = False) -> Any:
    """A callable (x0, U, p) -> (Y, dY or None[, x end]) over N samples: ``step`` maps
    (x, u, p) to the next x, ``out`` to y (and with ``sens`` its sensitivities dY); ``end``
    also returns the state N steps on (a shooting interval's end). Compiled when a C compiler
    is there, else CasADi's virtual machine."""
    ny = out.numel_out(0)
    ndy = out.numel_out(1) if sens else 0
    source = _LOOP % dict(sz_arg=max(step.sz_arg(), out.sz_arg()),
                          sz_res=max(step.sz_res(), out.sz_res(), 2),
                          sz_iw=max(step.sz_iw(), out.sz_iw()),
                          sz_w=max(step.sz_w(), out.sz_w()), nx=nx, nu=nu, ny=ny,
                          dy_res=f"dY + k * {ndy}" if sens else "0",
                          out=out.name(), step=step.name())
    lib = _build([step, out], source)
    if lib is not None:
        try:
            return _Loop(lib, nx, nu, ny, ndy, end, sens)
        except OSError:
            pass
    return _vm_loop(step, out, nx, nu, npar, N, sens, end)
