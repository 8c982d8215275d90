"""Compiled record loops for the grey-box engine: the SX step and output functions of
:mod:`heli_id.solvers.greybox.sensitivity` generated as C by CasADi, a plain C loop over the samples
around them, compiled once with the system's C compiler and cached on disk; called through
ctypes. Without a compiler (or with ``HELI_ID_NO_COMPILE=1``) the same functions run in
CasADi's virtual machine: identical numbers, several times slower on long records.

Cache: ``$HELI_ID_CACHE``, else ``$XDG_CACHE_HOME/heli-id``, else ``~/.cache/heli-id``, in a
folder per CasADi version, created 0700. A library's name is the sha256 of what it is made of
(the generated C, the compiler with its version and flags, the CasADi version and the
machine): a changed model is a new library, an unchanged one is never compiled twice. The
library's own SHA-256 is stored beside it (``k_….so.sha256``) and checked before every load: a
library loaded into this process runs with its rights, so one whose bytes were replaced is
not loaded (said once, rebuilt), and a cache folder that others can write (or not owned by
this user) is not used at all. A build happens in a private temporary folder and the finished
library is moved into place atomically, so that processes of a parallel batch never load a
half-written file. An unusable cache folder only means the library lives for this process.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import stat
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


@functools.lru_cache(maxsize=None)
def compiler_id(cc: str) -> str:
    """The compiler's path and its version line (a new compiler is a new library)."""
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30)
        return f"{cc}|{r.stdout.splitlines()[0] if r.stdout else r.returncode}"
    except (OSError, subprocess.SubprocessError):
        return cc


def _key(c_source: str, cc: str) -> str:
    """What a library is made of: the generated C, the compiler and its flags, the CasADi
    version and the machine."""
    import casadi as ca

    h = hashlib.sha256(c_source.encode())
    h.update(" ".join([compiler_id(cc), *FLAGS]).encode())
    h.update(f"{ca.__version__}|{platform.machine()}|{sys.platform}".encode())
    return h.hexdigest()[:32]


_WARNED: set[str] = set()


def _warn(text: str) -> None:
    if text not in _WARNED:
        _WARNED.add(text)
        print(f"heli-id: warning: {text}", file=sys.stderr)


def private_folder(folder: str) -> bool:
    """The cache folder, created 0700 where missing; True when it and its parent folder of
    kernels are this user's and writable by no one else (a library found there is loaded into
    this process: a folder others can write is refused, said once)."""
    root = os.path.dirname(folder)
    try:
        for f in (root, folder):
            if not os.path.isdir(f):
                os.makedirs(f, 0o700, exist_ok=True)
    except OSError:
        return False
    for f in (root, folder):
        st = os.lstat(f)
        if stat.S_ISLNK(st.st_mode) or st.st_uid != os.geteuid() or st.st_mode & 0o022:
            _warn(f"the kernel cache {f} is writable by others or not yours: not used "
                  "(kernels are built for this process only; make it 0700)")
            return False
    return os.access(folder, os.W_OK)


def verified_library(lib: str) -> bool:
    """The library exists, is a regular file, and its bytes have the SHA-256 stored beside it
    (``NAME.so.sha256``); a mismatch is said once, and the library rebuilt."""
    from heli_id.io.atomic import read_nofollow

    if not os.path.lexists(lib):
        return False
    try:
        want = read_nofollow(lib + ".sha256").decode("ascii").strip()
        ok = hashlib.sha256(read_nofollow(lib)).hexdigest() == want
    except (OSError, UnicodeDecodeError):
        ok = False
    if not ok:
        _warn(f"the compiled kernel {lib} does not match its recorded SHA-256: not loaded, "
              "rebuilt")
    return ok


def _generate(funcs, source: str, folder: str) -> str:
    """The C of ``funcs`` and the loop, in ``folder``; returns its text."""
    import casadi as ca

    cg = ca.CodeGenerator("kernel.c", {"with_header": False})
    for f in funcs:
        cg.add(f)
    cg.generate(folder + os.sep)
    src = os.path.join(folder, "kernel.c")
    with open(src, "a") as fh:
        fh.write("\n" + source)
    with open(src) as fh:
        return fh.read()


def _build(funcs, source: str) -> str | None:
    """The path of a shared library holding ``funcs`` and ``source``, built once and verified
    by its SHA-256 before every load; None when no compiler is there or the build fails."""
    cc = find_compiler()
    if cc is None:
        return None
    tmp = tempfile.mkdtemp(prefix="heli-id-build-")            # private (0700)
    key = _key(_generate(funcs, source, tmp), cc)
    folder = cache_dir()
    trusted = private_folder(folder)
    target = os.path.join(folder, f"k_{key}.so")
    if trusted and verified_library(target):
        shutil.rmtree(tmp, ignore_errors=True)
        return target
    return compile_into_cache(cc, os.path.join(tmp, "kernel.c"), target, trusted, ("-lm",))


def compile_into_cache(cc: str, src: str, target: str, trusted: bool,
                       libs: tuple[str, ...] = ()) -> str | None:
    """``src`` (in a private build folder, removed after) compiled and installed as the
    cache's ``target``: its path; the build folder's copy, for this process only, when the
    cache is not ``trusted``; None when the build fails."""
    tmp = os.path.dirname(src)
    so = os.path.join(tmp, os.path.basename(target))
    r = subprocess.run([cc, *FLAGS, src, "-o", so, *libs], capture_output=True, text=True)
    if r.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        return None
    if not trusted:                     # this process only (the cache is not usable): the
        import atexit                   # build folder removed when the process ends

        atexit.register(shutil.rmtree, tmp, True)
        return so
    install_library(so, target)
    shutil.rmtree(tmp, ignore_errors=True)
    return target


def install_library(so: str, target: str) -> None:
    """``so`` (built in a private folder) installed as ``target`` in the cache: its SHA-256
    written beside it first (``NAME.so.sha256``, what :func:`verified_library` checks before
    every load), then the library, by rename."""
    from heli_id.io.atomic import write_text

    with open(so, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    write_text(target + ".sha256", digest + "\n")      # the hash first, then the library
    staged = os.path.join(os.path.dirname(target), f".{os.path.basename(target)}.{os.getpid()}")
    shutil.copyfile(so, staged)
    os.replace(staged, target)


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
