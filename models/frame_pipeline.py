"""A camera pipeline with latency: each frame is computed in a worker thread while the caller goes on,
and delivered a fixed number of frames later.

    pipe = FramePipeline(compute, latency_frames=1)
    done = pipe.step(t, inputs)     # starts compute(t, *inputs) in a worker; returns the (t_frame, result)
                                    # due now (the frame started latency_frames calls ago), or None
    pipe.discard()                  # joins the worker, forgets every pending frame

Only one frame is computed at a time: a call first joins the frame started by the previous call, so the
frames are computed one after the other, in the order they were started, whatever the thread timing
(a seeded noise stream inside ``compute`` is drawn in the same order as without the thread). While the
worker runs, the caller's thread is free: OpenCV releases the GIL in its kernels, so the frame overlaps
with what the caller does until its next call. ``inputs`` must be copies the caller will not change.
An exception in ``compute`` is raised by the call that joins it, as :class:`FrameError` naming the
frame's time. ``threaded=False`` computes each frame within the call that starts it (the same results,
delivered at the same calls; an error is raised at once): in a process where the caller's own work holds
the GIL, the worker thread can cost more than it overlaps (docs/performance.md).
"""
from __future__ import annotations

import os
import pickle
import socket
import struct
import sys
import threading
import time
from collections import deque
from typing import Any, Callable


class FrameError(RuntimeError):
    """The computation of a frame failed in the worker thread."""


class FramePipeline:
    """Frames computed one at a time in a worker thread, each delivered ``latency_frames`` calls after
    the call that started it (``latency_frames`` >= 1)."""

    def __init__(self, compute: Callable[..., Any], latency_frames: int, threaded: bool = True):
        if int(latency_frames) != latency_frames or latency_frames < 1:
            raise ValueError(f"latency_frames must be an integer >= 1, got {latency_frames!r}")
        self._compute = compute
        self.latency_frames = int(latency_frames)
        self.threaded = bool(threaded)   # False: each frame computed within the call that starts it
        self._thread: threading.Thread | None = None
        self._running: list = []            # [t, result, exception] of the frame in the worker
        self._done: deque = deque()         # (t, result) computed, not yet delivered

    def _work(self, slot: list, inputs: tuple) -> None:
        try:
            slot[1] = self._compute(slot[0], *inputs)
        except BaseException as exc:  # noqa: BLE001 - re-raised by the joining call
            slot[2] = exc

    def _join(self) -> None:
        if self._thread is None:
            return
        self._thread.join()
        self._thread = None
        self._finish()

    def _finish(self) -> None:
        t, result, exc = self._running
        if exc is not None:
            where = " in the worker thread" if self.threaded else ""
            raise FrameError(f"the frame at t={t!r} failed{where}: {type(exc).__name__}: {exc}") from exc
        self._done.append((t, result))

    def step(self, t: float, inputs: tuple = ()):
        """Join the frame in progress, start the frame of time ``t`` on ``inputs``; return the
        ``(t_frame, result)`` due at this call (started ``latency_frames`` calls ago) or None."""
        self._join()
        due = self._done.popleft() if len(self._done) >= self.latency_frames else None
        self._running = [t, None, None]
        if not self.threaded:
            self._work(self._running, tuple(inputs))
            self._finish()
            return due
        self._thread = threading.Thread(target=self._work, args=(self._running, tuple(inputs)),
                                        name=f"frame t={t:.4f}", daemon=True)
        self._thread.start()
        return due

    @property
    def busy(self) -> bool:
        """A frame is being computed (or computed and not yet joined)."""
        return self._thread is not None

    def discard(self) -> None:
        """Wait for the frame in progress (its result or error is dropped) and forget every pending frame."""
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join()
        self._done.clear()


# -- the same pipeline with the computing object in a child process -------------------------------------------
#
# The child is the running interpreter started on ``_CHILD_BOOT`` (``subprocess``, with this interpreter's flags,
# as multiprocessing's "spawn" would), which runs this very file with ``runpy.run_path`` (a reference to the
# standard library: the child imports none of the project's modules from the wrong place; an FMU imports its
# bundled copies in isolation, and they are not in sys.modules afterwards). The two ends talk over a socket pair
# (``_Channel``: length-prefixed pickles). The first message, sent as the child starts (:class:`WorkerProcess`),
# gives it the parent's sys.path, ``root`` (put first on it) and ``module``, which it imports at once; the second,
# sent when the parent knows them (:class:`ProcessFramePipeline`), ``factory`` and ``kwargs``: the child builds
# ``getattr(module, factory)(**kwargs)``, answers (the start-up's one reply, or its error, an import's included)
# and serves calls, one at a time, until the socket closes: when the parent ends (even killed), the child's next
# read sees the end of the stream and it exits. Not multiprocessing's Process: its start-up (the resource tracker,
# a second interpreter the first time, and the spawn bootstrap in the child) cost ~50-90 ms of every run's
# loading, and the pipeline needs none of it (no shared memory, no semaphores).

_CHILD_RUN_NAME = "__frame_pipeline_child__"
_CHILD_BOOT = ("import runpy, sys; runpy.run_path(sys.argv[1], run_name=sys.argv[2])  # frame_pipeline worker")
_LENGTH = struct.Struct("!Q")
REPLY_TIMEOUT_S = 60.0
"""How long the parent waits for one reply of its worker process (a frame, a call, the start-up) before it
counts the child as stalled (stopped, deadlocked, swapped out) and kills it. A rendered frame takes 10-40 ms
and the start-up 0.2-2 s, so a minute is beyond any load short of a stall. The Vision unit's ``worker_timeout``."""


class WorkerSetupError(RuntimeError):
    """No Python interpreter to start the worker process with (or it cannot be executed)."""


class _Channel:
    """Pickled messages over a stream socket, each an 8-byte big-endian length and the pickle. ``send`` never
    raises SIGPIPE (MSG_NOSIGNAL: a host that does not ignore it would die with its worker); a closed peer is
    BrokenPipeError / OSError there and EOFError in ``recv``."""

    def __init__(self, sock: socket.socket):
        self._sock = sock

    def send(self, message) -> None:
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        self._sock.sendall(_LENGTH.pack(len(data)) + data, socket.MSG_NOSIGNAL)

    def recv(self, timeout: float | None = None):
        """The next message; with ``timeout`` (s) TimeoutError if it has not arrived whole by then (the channel
        is then out of step: close it)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        (size,) = _LENGTH.unpack(self._exactly(_LENGTH.size, deadline))
        return pickle.loads(self._exactly(size, deadline))

    def _exactly(self, size: int, deadline: float | None = None) -> bytearray:
        buf = bytearray(size)
        view, got = memoryview(buf), 0
        while got < size:
            if deadline is not None:
                self._sock.settimeout(max(deadline - time.monotonic(), 0.0) or 1e-6)
            n = self._sock.recv_into(view[got:])
            if n == 0:
                raise EOFError("the other end closed the connection")
            got += n
        return buf

    def close(self) -> None:
        self._sock.close()

    def close_and_await_end(self, timeout: float) -> bool:
        """Tell the other end there is nothing more (it reads EOF), drop what it still sends, and wait until its
        end closes (the child: when it exits); False if that takes longer than ``timeout`` s. Then close."""
        try:
            self._sock.shutdown(socket.SHUT_WR)
            self._sock.settimeout(timeout)
            while self._sock.recv(1 << 16):
                pass
            return True
        except TimeoutError:
            return False
        except OSError:
            return True                       # the other end is gone already
        finally:
            self._sock.close()


def python_interpreter() -> str:
    """The running interpreter's own python executable (inside an FMU host, sys.executable may be the host's
    program): sys.executable if it is a python, else sys._base_executable, else <prefix>/bin/python3.
    Raises :class:`WorkerSetupError` when none exists."""
    candidates = [sys.executable, getattr(sys, "_base_executable", "")]
    for prefix in (sys.prefix, sys.exec_prefix, sys.base_prefix):
        for name in (f"python{sys.version_info[0]}.{sys.version_info[1]}", "python3", "python"):
            candidates.append(os.path.join(prefix, "bin", name))
    for path in candidates:
        if path and os.path.basename(path).startswith("python") and os.path.isfile(path) \
                and os.access(path, os.X_OK):
            return path
    raise WorkerSetupError(f"no python interpreter to start a worker process with (tried "
                           f"{', '.join(p for p in dict.fromkeys(candidates) if p)})")


def _interpreter_flags() -> list[str]:
    """This interpreter's command-line flags (-O, -B, -X ...), which multiprocessing gives a spawned child too."""
    import subprocess
    flags = getattr(subprocess, "_args_from_interpreter_flags", None)
    return list(flags()) if flags else []


def _start_child(label: str):
    """The child process on ``_CHILD_BOOT`` and the parent's end of its channel. Without ``site`` (-S): the
    child takes the parent's sys.path whole from the first message, and site's .pth files (an editable
    install's finder among them) cost 15-45 ms of the start-up here."""
    import subprocess
    parent_end, child_end = socket.socketpair()
    command = [python_interpreter(), *_interpreter_flags(), "-S", "-c", _CHILD_BOOT, __file__, _CHILD_RUN_NAME,
               str(child_end.fileno()), label]
    try:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, pass_fds=(child_end.fileno(),))
    except OSError as exc:
        parent_end.close()
        raise WorkerSetupError(f"the worker process cannot be started with {command[0]}: {exc}") from None
    finally:
        child_end.close()                     # the child's end lives in the child only: EOF when it ends
    return process, _Channel(parent_end)


class WorkerProcess:
    """A started child process that imports ``module`` (from ``root``, first on the parent's sys.path; None: from
    the parent's sys.path alone) at once and
    then waits to be told which object to build (:class:`ProcessFramePipeline`). Starting it costs the parent a
    fork and exec only; the child's start-up (the interpreter, the module's imports) runs while the parent goes on,
    and the pipeline built on it waits for what is left. :meth:`stop` (or dropping it) kills a child nobody built
    an object in: it holds nothing but its imports."""

    def __init__(self, root, module: str, label: str = "frame"):
        self.root, self.module, self.label = None if root is None else str(root), module, label
        self.process, self.channel = _start_child(f"{label} worker")
        try:
            self.channel.send({"sys_path": list(sys.path), "root": self.root, "module": module})
        except OSError:
            pass                              # the child ended at once: the pipeline's start-up says how

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    def stop(self) -> None:
        """Kill the child (nothing was built in it) and wait for it; again: nothing."""
        process, self.process = self.process, None
        if process is None:
            return
        self.channel.close()
        process.kill()
        process.wait()

    def __del__(self):
        try:
            self.stop()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


class ProcessFramePipeline:
    """:class:`FramePipeline`'s delivery (frame of call k returned by call k + ``latency_frames``) with the
    computing object built and kept in a child process: ``getattr(import(module), factory)(**kwargs)``, its
    method ``method`` computing each frame; ``decode`` (in the parent) turns each frame's result into what
    ``step`` delivers. ``call(name, *args)`` runs another of its methods at once (after the frame in progress)
    and returns its result. Results and arguments travel pickled: they must be built-in types or third-party
    objects (numpy arrays), since the parent may not know the child's modules by the same names (an FMU
    imports its bundled code in isolation). ``worker``: a :class:`WorkerProcess` started earlier on the same
    ``root`` and ``module`` (the pipeline takes it over; default: one started now). ``timeout``: seconds to wait
    for each reply (:data:`REPLY_TIMEOUT_S`); a child that does not answer within it is killed and the call
    raises :class:`FrameError` saying so."""

    def __init__(self, root, module: str, factory: str, kwargs: dict, latency_frames: int,
                 method: str = "measure", decode: Callable[[Any], Any] | None = None, label: str = "frame",
                 worker: WorkerProcess | None = None, timeout: float = REPLY_TIMEOUT_S):
        if int(latency_frames) != latency_frames or latency_frames < 1:
            raise ValueError(f"latency_frames must be an integer >= 1, got {latency_frames!r}")
        if not (isinstance(timeout, (int, float)) and 0 < timeout < float("inf")):
            raise ValueError(f"timeout must be a positive, finite number of seconds, got {timeout!r}")
        self.timeout = float(timeout)
        if worker is not None and (worker.root, worker.module) != (None if root is None else str(root), module):
            raise ValueError(f"the worker was started on {worker.module!r} from {worker.root}, not on "
                             f"{module!r} from {root}")
        self.latency_frames = int(latency_frames)
        self._method = method
        self._decode = decode or (lambda result: result)
        self._pending: float | None = None    # time of the frame sent, not yet received
        self._done: deque = deque()
        worker = worker or WorkerProcess(root, module, label)
        self._process, self._conn = worker.process, worker.channel
        worker.process = None                 # taken over: stopped by discard(), not by the worker's stop()
        try:
            try:
                self._conn.send({"factory": factory, "kwargs": kwargs})
            except OSError:
                pass                          # the child ended: _receive says how
            self._receive("start-up", None)   # the child built the object (or its error is raised here)
        except BaseException:
            self.discard()
            raise

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def _check_alive(self) -> None:
        if self._process is None:
            raise FrameError("the worker process was stopped (it stalled, or the pipeline was discarded)")

    def _receive(self, what: str, t):
        self._check_alive()
        try:
            status, value = self._conn.recv(self.timeout)
        except TimeoutError:
            pid = self._process.pid
            self._kill()
            raise FrameError(f"the worker process (pid {pid}) delivered nothing for {self.timeout:g} s, waiting "
                             f"for the {what}" + ("" if t is None else f" at t={t!r}")
                             + ": stalled (stopped, or hung); it was killed") from None
        except (EOFError, OSError):
            raise FrameError(f"the worker process (pid {self._process.pid}) ended (exit code "
                             f"{self._exit_code()}) before it delivered the {what}"
                             + ("" if t is None else f" at t={t!r}")) from None
        except BaseException:     # the wait cut short (a signal): the child is mid-reply, out of step; if it is
            self._kill()          # stopped, nothing else would end it (a failed instance is never freed)
            raise
        if status == "error":
            at = "" if t is None else f" at t={t!r}"
            raise FrameError(f"the {what}{at} failed in the worker process: {value}")
        return value

    def _join(self) -> None:
        if self._pending is None:
            return
        t, self._pending = self._pending, None
        self._done.append((t, self._decode(self._receive("frame", t))))

    def step(self, t: float, inputs: tuple = ()):
        """Receive the frame in progress, send the frame of time ``t`` on ``inputs``; return the
        ``(t_frame, result)`` due at this call (started ``latency_frames`` calls ago) or None."""
        self._join()
        due = self._done.popleft() if len(self._done) >= self.latency_frames else None
        self._send(self._method, t, tuple(inputs))
        self._pending = t
        return due

    def call(self, name: str, t: float, *args):
        """Run the object's method ``name(t, *args)`` in the child now and return its result."""
        self._join()
        self._send(name, t, args)
        return self._receive(f"call {name}", t)

    def _send(self, name, t, args) -> None:
        self._check_alive()
        try:
            self._conn.send((name, t, args))
        except (BrokenPipeError, OSError):
            raise FrameError(f"the worker process (pid {self._process.pid}) ended (exit code "
                             f"{self._exit_code()}) before the frame at t={t!r} was sent") from None

    def _exit_code(self):
        """The child's exit status once it has ended (-N: killed by signal N); None if it still runs after 5 s."""
        import subprocess
        try:
            return self._process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return None

    @property
    def busy(self) -> bool:
        return self._pending is not None

    def _kill(self) -> None:
        """A stalled child: killed at once (SIGKILL ends a stopped process too) and waited for."""
        process, self._process = self._process, None
        self._pending = None
        self._conn.close()
        if process is not None:
            process.kill()
            process.wait()

    def discard(self) -> None:
        """Stop the child (it finishes the frame in progress, whose result is dropped) and wait for it."""
        self._done.clear()
        self._pending = None
        process, self._process = self._process, None
        if process is None:
            return
        import subprocess
        ended = False
        try:
            # the child's next read sees EOF: it exits at once (os._exit), which closes its end of the channel.
            # Waiting for that, not polling the process (Popen.wait with a timeout sleeps up to 50 ms a round)
            ended = self._conn.close_and_await_end(timeout=10)
        finally:
            try:
                process.wait(timeout=5 if ended else 0.001)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(timeout=5)

    def __del__(self):
        try:
            self.discard()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _serve(conn: _Channel) -> None:
    """The child's loop: take the module and import it, take the object's settings and build it, then answer
    (method, t, args) calls until the channel closes."""
    import signal
    # Ctrl-C in a terminal signals the whole process group: the parent decides what an interrupt does (it ends
    # the run and then this child, through the channel); the child must not die in the middle of a frame
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        where = conn.recv()                   # at once: the module is imported while the parent goes on
    except (EOFError, OSError):
        return
    module, failed = _import_module(where)
    try:
        build = conn.recv()                   # the object's settings (the unit's parameters)
    except (EOFError, OSError):
        return                                # not needed after all: the parent closed the channel
    obj, failed = (None, failed) if failed else _build(module, build)
    if failed:
        conn.send(("error", failed))
        return
    conn.send(("ok", None))
    while True:
        try:
            name, t, args = conn.recv()
        except (EOFError, OSError):
            return                            # the parent closed the pipe or ended
        try:
            reply = ("ok", getattr(obj, name)(t, *args))
        except Exception as exc:  # noqa: BLE001 - re-raised by the parent's joining call
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            return


def _failure(exc: BaseException) -> str:
    import traceback
    return f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"


def _import_module(where: dict):
    """(module, None) or (None, the failure's report): the parent hears of it when it asks for the object."""
    import importlib
    sys.path[:] = [where["root"], *where["sys_path"]] if where["root"] else where["sys_path"]
    try:
        return importlib.import_module(where["module"]), None
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        return None, _failure(exc)


def _build(module, build: dict):
    """(the object, None) or (None, the failure's report)."""
    try:
        return getattr(module, build["factory"])(**build["kwargs"]), None
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        return None, _failure(exc)


def _child_main(fd: int) -> None:
    """Serve, then end the process at once: nothing is left to finalize (a frame's files are written and closed
    within the call that saves them), and the parent waits for the exit when it stops the worker."""
    code = 0
    try:
        _serve(_Channel(socket.socket(fileno=fd)))
    except BaseException:  # noqa: BLE001 - a bug in the loop itself: its traceback on stderr, exit code 1
        import traceback
        traceback.print_exc()
        code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001
            pass
    os._exit(code)


if __name__ == _CHILD_RUN_NAME:       # _CHILD_BOOT: argv = [-c, this file, run name, socket fd, label]
    _child_main(int(sys.argv[3]))
