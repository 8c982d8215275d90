"""Atomic file writes (a temporary file beside the target, then ``os.replace``) and the one check
of every output path a command will write (:func:`check_outputs`).

An interrupted or failed run therefore leaves either the old file or none, never half of one.
Every output is checked before any work (and so before anything is written): it names no input,
no two outputs name one file, its name ends as its writer's format does, it is not a folder,
its folder exists and is writable, and an existing file there is not read-only (a permission is
respected: such a file is refused, never renamed over). Only ``batch --out`` (and the
``--out`` of commands writing a folder of their own) create folders; a plain ``-o`` does not.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from typing import Iterable, Iterator, Sequence

from heli_id.errors import InputError

TEMP_PREFIX = ".heli-id-"


def _host() -> str:
    import hashlib
    import socket

    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _writable(path: str) -> bool:
    """Writable by this process and not stripped of every write bit (which root would ignore:
    a 0444 file or a 0555 folder is read-only whoever runs)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return os.access(path, os.W_OK) and bool(mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _label(option: str | None, path: str) -> str:
    return f"{option} {path}" if option else path


def refuse_empty(path: str | os.PathLike, option: str | None = None) -> None:
    """An output named by an empty (or blank) path is refused, never taken as "not given"."""
    if not os.fspath(path).strip():
        raise InputError(f"{option or 'output'}: an empty path: give a name (nothing was "
                         "written)")


def check_location(path: str | os.PathLike, option: str | None = None) -> None:
    """One output's place: not a folder, its folder there and writable, not read-only."""
    path = os.fspath(path)
    where = _label(option, path)
    if os.path.isdir(path):
        raise InputError(f"{where}: is a folder: give a file name (nothing was written)")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputError(f"{where}: no such folder {os.path.dirname(path) or parent}: create it "
                         "first (nothing was written)")
    if not _writable(parent):
        raise InputError(f"{where}: the folder {os.path.dirname(path) or '.'} is not writable "
                         "(nothing was written)")
    if os.path.lexists(path) and not os.path.islink(path) and not _writable(path):
        raise InputError(f"{where}: the file is read-only: not replaced (nothing was written)")


def check_folder(path: str | os.PathLike, option: str | None = None) -> None:
    """An output folder (``--figures``): a folder or nothing yet, inside a writable folder."""
    path = os.fspath(path)
    where = _label(option, path)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise InputError(f"{where}: is a file, not a folder (nothing was written)")
    if os.path.isdir(path):
        if not _writable(path):
            raise InputError(f"{where}: the folder is not writable (nothing was written)")
        return
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent) or not _writable(parent):
        raise InputError(f"{where}: cannot be created: {os.path.dirname(path) or '.'} is not "
                         "a writable folder (nothing was written)")


def check_outputs(outputs: Iterable[tuple[str | None, str | os.PathLike | None]
                                    | str | os.PathLike | None],
                  inputs: Sequence[str | os.PathLike] = (),
                  suffixes: dict[str, Sequence[str]] | None = None,
                  folders: Sequence[str] = ()) -> None:
    """Every check of the paths a command will write, before any work, in one place.

    ``outputs``: ``(option, path)`` pairs (or bare paths; None: not written); ``inputs``: the
    files read (an output naming one would destroy it); ``suffixes``: option → the endings its
    writer's format takes (``{"-o": (".mat",)}``); ``folders``: the options naming a folder."""
    pairs = [o if isinstance(o, tuple) else (None, o) for o in outputs]
    pairs = [(opt, os.fspath(p)) for opt, p in pairs if p is not None]
    for opt, p in pairs:
        refuse_empty(p, opt)
    real_in = {os.path.realpath(os.fspath(p)): os.fspath(p) for p in inputs if p}
    for opt, p in pairs:
        if os.path.realpath(p) in real_in:
            raise InputError(f"{p}: this output would overwrite the input "
                             f"{real_in[os.path.realpath(p)]}: choose another name")
    seen: dict[str, tuple[str | None, str]] = {}
    for opt, p in pairs:
        key = os.path.realpath(p)
        if key in seen:
            first = seen[key]
            raise InputError(f"{_label(first[0], first[1])} and {_label(opt, p)} name one file: "
                             "give each output its own name (nothing was written)")
        seen[key] = (opt, p)
    for opt, p in pairs:
        ends = (suffixes or {}).get(opt or "")
        if ends and not p.lower().endswith(tuple(e.lower() for e in ends)):
            raise InputError(f"{_label(opt, p)}: this output is written as {ends[0][1:].upper()}"
                             f": give a name ending in {' or '.join(ends)}")
    for opt, p in pairs:
        if opt in folders:
            check_folder(p, opt)
        else:
            check_location(p, opt)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[str]:
    """Yield a temporary path to write; on success it replaces ``target``. Its folder must
    exist (nothing here creates folders); a read-only ``target`` is refused, not replaced.
    The temporary's name carries this process's id and host (``.heli-id-PID-HOST-…``), so a
    later run can tell a dead writer's leftover from a live one's (:func:`stale_temporaries`).
    A replaced file keeps its permission bits (:func:`_mode_for`)."""
    target = os.fspath(target)
    folder = os.path.dirname(os.path.abspath(target))
    if os.path.lexists(target) and not os.path.islink(target) and not _writable(target):
        raise InputError(f"{target}: the file is read-only: not replaced")
    suffix = os.path.splitext(target)[1]
    try:
        fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-{_host()}-",
                                   suffix=suffix, dir=folder)
    except OSError as e:
        raise InputError(f"{target}: cannot write here ({e.strerror or e})") from None
    os.close(fd)
    os.chmod(tmp, _mode_for(target))
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if full_disk(e):
            raise InputError(f"{target}: cannot write it ({full_disk(e)}): nothing was "
                             "written") from None
        raise


def _mode_for(target: str) -> int:
    """The permission bits of the file ``target`` replaces (a private file stays private), or
    for a new file (or a symbolic link, replaced by a file of its own) the umask's default."""
    with contextlib.suppress(OSError):
        st = os.lstat(target)
        if stat.S_ISREG(st.st_mode):
            return stat.S_IMODE(st.st_mode) & 0o777
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def full_disk(e: BaseException) -> str | None:
    """What a write that failed for want of room says (no space, quota, file too large, an
    I/O error; zlib's "error while flushing" when a compressed PDF stream cannot be written),
    or None for any other error."""
    import errno
    import zlib

    if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG,
                                              errno.EIO):
        return e.strerror or str(e)
    if isinstance(e, zlib.error):
        return f"the disk is full or failing: {e}"
    return None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True                   # someone else's live process
    return True


def stale_temporaries(folder: str, max_age: float = 3600.0) -> list[str]:
    """The temporaries of :func:`atomic_path` in ``folder`` whose writer is gone: the process
    named in the file name no longer runs on this machine, or (another machine's, or no pid)
    the file is older than ``max_age`` seconds. A live writer's file is never listed. Symlinks are not
    followed."""
    import time

    out = []
    try:
        names = os.listdir(folder)
    except OSError:
        return out
    now, host = time.time(), _host()
    for name in names:
        if not name.startswith(TEMP_PREFIX):
            continue
        path = os.path.join(folder, name)
        try:
            st = os.lstat(path)
        except OSError:
            continue
        if not stat.S_ISREG(st.st_mode) and not stat.S_ISLNK(st.st_mode):
            continue
        parts = name[len(TEMP_PREFIX):].split("-")
        pid = int(parts[0]) if len(parts) > 2 and parts[0].isdigit() and parts[1] == host \
            else None
        old = now - st.st_mtime > max_age
        if old or (pid is not None and pid != os.getpid() and not _pid_alive(pid)):
            out.append(path)
    return out


def write_bytes(target: str | os.PathLike, data: bytes) -> None:
    with atomic_path(target) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def write_text(target: str | os.PathLike, text: str) -> None:
    write_bytes(target, text.encode("utf-8"))


# ------------------------------------------------------------- inside an output folder
# An output folder (``batch --out``) may sit on a shared drive: whatever is in it is untrusted
# input. A symbolic link inside it is never followed: a folder that is one is refused, a file
# that is one is read as missing (and replaced by a real file on writing, ``os.replace``
# replacing the link itself, never its target).

def inside(root: str | os.PathLike, *parts: str) -> str:
    """The folder ``root/parts…``, created where missing, refused (one line) where any part
    below ``root`` is a symbolic link or not a folder. ``root`` is the user's own name."""
    path = os.fspath(root)
    for part in parts:
        path = os.path.join(path, part)
        if os.path.islink(path):
            raise InputError(f"{path}: is a symbolic link inside the output folder: not "
                             "followed (remove it)")
        if not os.path.lexists(path):
            with contextlib.suppress(FileExistsError):      # a concurrent batch made it
                os.mkdir(path)
        if os.path.islink(path) or not os.path.isdir(path):
            raise InputError(f"{path}: is not a folder (remove it)")
    return path


def read_regular(path: str | os.PathLike, limit: int | None = None, *,
                 follow: bool = True) -> bytes:
    """A regular file's bytes, or ``OSError``: opened without blocking (a FIFO or a device is
    refused, never waited on), with ``O_NOFOLLOW`` unless ``follow`` (a symbolic link: refused),
    and no more than ``limit`` bytes (a larger file, sparse or not, is refused unread)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(os.fspath(path), flags)
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise OSError(f"{os.fspath(path)}: not a regular file")
        if limit is not None and st.st_size > limit:
            raise OSError(f"{os.fspath(path)}: {st.st_size} bytes, over the limit of {limit}")
        data = fh.read() if limit is None else fh.read(limit + 1)
        if limit is not None and len(data) > limit:
            raise OSError(f"{os.fspath(path)}: over the limit of {limit} bytes")
        return data


def read_nofollow(path: str | os.PathLike, limit: int | None = None) -> bytes:
    """:func:`read_regular` of a file in an output folder: a symbolic link is refused."""
    return read_regular(path, limit, follow=False)


def remove_stale(folder: str | os.PathLike) -> list[str]:
    """Remove :func:`stale_temporaries` of ``folder`` (the entries themselves: a link is
    unlinked, never followed); the paths removed."""
    gone = []
    for path in stale_temporaries(os.fspath(folder)):
        with contextlib.suppress(OSError):
            os.unlink(path)
            gone.append(path)
    return gone
