"""Reports drawn by a helper process that imports matplotlib while the fit runs.

A command that will write a report starts :func:`drawer` before its fit. The helper process
imports matplotlib and the PDF backend (about 0.4 s, as long as many fits) on another core,
then waits for the documents: the command's wall time becomes the longer of the two instead
of their sum. The documents travel as plain data (:mod:`heli_id.report.document`) over a
pipe between the two processes of one command; nothing is stored.

The helper is used only where it can pay: on Linux (it is forked; macOS's system libraries
are not safe across fork without exec), with at least two usable cores, while matplotlib is
not imported yet (a process that has drawn before, such as the demo or a batch worker,
draws in its own process), and not with ``HELI_ID_REPORT_HELPER=0`` in the environment (the
benchmark measures what the helper buys with it).

Whatever goes wrong with the helper (it cannot start, it is not ready within
:data:`READY_TIMEOUT`, it dies, it fails), the report is drawn in the command's own process,
so a failure shows as it would without the helper. A command interrupted while the helper
draws stops the helper, which removes its temporary file; a helper whose command has died
discards what it drew instead of writing it.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import sys
import warnings

from heli_id.errors import InputError

_HEADER = struct.Struct("<Q")
READY_TIMEOUT = 60.0      # [s] for the helper's imports (a first run builds the font cache)
_unreaped: list[int] = []  # helpers left to end their imports after their command had failed


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _send(stream, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _receive(stream):
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None                                  # the other side has closed the pipe
    (n,) = _HEADER.unpack(head)
    data = stream.read(n)
    return pickle.loads(data) if len(data) == n else None


def _local(job):
    from heli_id.report import pdf

    kind, args, kw = job
    return {"report": pdf.write_report, "figures": pdf.write_figures}[kind](*args, **kw)


def _flush_std() -> None:
    for stream in (sys.stdout, sys.stderr):          # None when the command's is closed
        try:
            if stream is not None:
                stream.flush()
        except (OSError, ValueError):
            pass


def _reap() -> None:
    for pid in list(_unreaped):
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            done = pid
        if done:
            _unreaped.remove(pid)


class Drawer:
    """Writes reports and figures, in the helper process when one was started."""

    def __init__(self, start: bool):
        self._pid = None
        _reap()
        if start and sys.platform.startswith("linux") and "matplotlib" not in sys.modules \
                and usable_cores() >= 2 and os.environ.get("HELI_ID_REPORT_HELPER") != "0":
            self._fork()

    def _fork(self) -> None:
        """A forked helper: it shares what is imported already (numpy) and starts at once."""
        fds: list[int] = []
        try:
            fds.extend(os.pipe())
            fds.extend(os.pipe())
            jobs_r, jobs_w, answers_r, answers_w = fds
            _flush_std()
            with warnings.catch_warnings():
                # Python 3.12+ warns of fork in a process with threads (numpy's BLAS pool, idle
                # here); the helper only imports and draws, and READY_TIMEOUT bounds a hang
                warnings.filterwarnings("ignore", ".*fork", DeprecationWarning)
                pid = os.fork()
        except OSError:
            for fd in fds:
                os.close(fd)
            return
        if pid == 0:                                     # the helper
            try:
                os.close(jobs_w)
                os.close(answers_r)
                _serve(os.fdopen(jobs_r, "rb"), os.fdopen(answers_w, "wb"))
            finally:
                os._exit(0)       # never back into the command's code; no teardown
        os.close(jobs_r)
        os.close(answers_w)
        self._pid, self._ready, self._pending = pid, False, False
        self._jobs = os.fdopen(jobs_w, "wb")
        self._answers = os.fdopen(answers_r, "rb")

    def _wait_ready(self) -> bool:
        if not self._ready:
            fd = self._answers.fileno()
            if select.select([fd], [], [], READY_TIMEOUT)[0] and \
                    _receive(self._answers) == ("ready", None):
                self._ready = True
        return self._ready

    def _run(self, job):
        if self._pid is not None:
            answer, hung = None, False
            try:
                if self._wait_ready():
                    self._pending = True
                    _send(self._jobs, job)
                    answer = _receive(self._answers)
                    self._pending = False
                else:
                    hung = True
            except Exception:        # noqa: BLE001 - a pipe or pickling failure: draw here
                self._pending = False
            if answer is not None:
                status, value = answer
                if status == "ok":
                    return value
                if status == "input":
                    raise InputError(value)
            self.close(kill=hung)   # it died, failed or hangs: draw here, where a failure
        return _local(job)          # shows as usual

    def write_report(self, documents, path, **kw) -> None:
        self._run(("report", (documents, os.fspath(path)), kw))

    def write_figures(self, figures, folder, prefix, fmt="pdf") -> list[str]:
        return self._run(("figures", (figures, os.fspath(folder), prefix, fmt), {}))

    def close(self, kill: bool = False) -> None:
        pid, self._pid = self._pid, None
        if pid is None:
            return
        for f in (self._jobs, self._answers):          # end of jobs: the helper exits
            try:
                f.close()
            except OSError:
                pass
        if kill:
            os.kill(pid, signal.SIGKILL)
        elif self._pending:          # interrupted while it draws: stop it (it removes its file)
            os.kill(pid, signal.SIGTERM)
        elif not self._ready:        # never used (the command failed): let it end its imports
            _unreaped.append(pid)    # (killing it could leave matplotlib's font cache torn)
            _reap()
            return
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def drawer(wanted: bool) -> Drawer:
    """A :class:`Drawer`; ``wanted``: the command will draw (start the helper now)."""
    return Drawer(bool(wanted))


def _stop(signum, frame):
    raise KeyboardInterrupt        # unwinds the drawing: atomic_path removes its temporary file


def _draw_job(job, parent: int):
    """One job in the helper. A report is drawn under a private name and put in place only
    while its command is alive (a command that died wrote nothing)."""
    kind, args, kw = job
    if kind != "report":
        return _local(job)
    documents, path = args
    d, name = os.path.split(os.path.abspath(path))
    private = os.path.join(d, f".heli-id-helper-{os.getpid()}-{name}")
    try:
        _local(("report", (documents, private), kw))
        if os.getppid() != parent:
            raise KeyboardInterrupt
        os.replace(private, path)
    finally:
        if os.path.exists(private):
            os.unlink(private)


def _serve(inp, out) -> None:
    """The helper: import matplotlib, say so, then draw each job read from ``inp`` until it
    closes."""
    parent = os.getppid()
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C reaches the command, which stops it
    from heli_id.report.style import matplotlib

    matplotlib(report=True)
    import matplotlib.backends.backend_pdf  # noqa: F401
    import matplotlib.figure  # noqa: F401

    _send(out, ("ready", None))
    while True:
        try:
            job = _receive(inp)
        except Exception:                # noqa: BLE001 - a job that cannot be read ends it
            return
        if job is None:
            return
        try:
            answer = ("ok", _draw_job(job, parent))
        except InputError as e:
            answer = ("input", str(e))
        except Exception:                # noqa: BLE001 - the command redraws it and shows it
            answer = ("failed", None)
        _send(out, answer)
