"""Reports drawn by a helper process that imports matplotlib while the fit runs.

A command that will write a report starts :func:`drawer` before its fit. The helper process
imports matplotlib and the PDF backend (about 0.4 s, as long as many fits) on another core,
then waits for the documents: the command's wall time becomes the longer of the two instead
of their sum. The documents travel as plain data (:mod:`heli_id.report.document`) over a
pipe between the two processes of one command; nothing is stored.

The helper is used only where it can pay: with at least two usable cores and matplotlib not
yet imported (a test session, the demo or a batch worker that has drawn before draws in its
own process), and not with ``HELI_ID_REPORT_HELPER=0`` in the environment (the benchmark
measures what the helper buys with it). Whatever goes wrong with the helper (it cannot start, it dies), the report is
drawn in the command's own process, so a failure shows as it would without the helper.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import sys

from heli_id.errors import InputError

_HEADER = struct.Struct("<Q")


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


class Drawer:
    """Writes reports and figures, in the helper process when one was started."""

    def __init__(self, start: bool):
        self._pid = None
        if start and sys.platform.startswith("linux") and "matplotlib" not in sys.modules \
                and usable_cores() >= 2 and os.environ.get("HELI_ID_REPORT_HELPER") != "0":
            self._fork()

    def _fork(self) -> None:
        """A forked helper: it shares what is imported already (numpy) and starts at once.
        Linux only: macOS's system libraries are not safe across fork without exec."""
        jobs_r, jobs_w = os.pipe()
        answers_r, answers_w = os.pipe()
        try:
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
        except OSError:
            for fd in (jobs_r, jobs_w, answers_r, answers_w):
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
        self._pid, self._busy = pid, False
        self._jobs = os.fdopen(jobs_w, "wb")
        self._answers = os.fdopen(answers_r, "rb")

    def _run(self, job):
        if self._pid is not None:
            self._busy = True
            try:
                _send(self._jobs, job)
                answer = _receive(self._answers)
            except Exception:        # noqa: BLE001 - a pipe or pickling failure: draw here
                answer = None
            if answer is not None:
                status, value = answer
                if status == "ok":
                    return value
                if status == "input":
                    raise InputError(value)
            self.close()            # it died or failed: draw here, where a failure shows as usual
        return _local(job)

    def write_report(self, documents, path, **kw) -> None:
        self._run(("report", (documents, os.fspath(path)), kw))

    def write_figures(self, figures, folder, prefix, fmt="pdf") -> list[str]:
        return self._run(("figures", (figures, os.fspath(folder), prefix, fmt), {}))

    def close(self) -> None:
        pid, self._pid = self._pid, None
        if pid is None:
            return
        for f in (self._jobs, self._answers):          # end of jobs: the helper exits
            try:
                f.close()
            except OSError:
                pass
        if not self._busy:          # never given a job (the command failed): do not wait for
            try:                    # its imports to end; it has written nothing
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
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


def _serve(inp, out) -> None:
    """The helper: import matplotlib, then draw each job read from ``inp`` until it closes."""
    from heli_id.report.style import matplotlib

    matplotlib(report=True)
    import matplotlib.backends.backend_pdf  # noqa: F401

    while True:
        try:
            job = _receive(inp)
        except Exception:                # noqa: BLE001 - a job that cannot be read ends it
            return
        if job is None:
            return
        try:
            answer = ("ok", _local(job))
        except InputError as e:
            answer = ("input", str(e))
        except Exception:                # noqa: BLE001 - the command redraws it and shows it
            answer = ("failed", None)
        _send(out, answer)
