"""A fork server for batch runs: every run still gets a fresh process, without the start-up.

Starting ``python -m hrm_opt.apps.batch.executors`` for each run costs 0.5-1 s before the
solve begins (the interpreter, numpy, scipy, Pinocchio, coal, CasADi, qpsolvers and the
method modules), most of a short run. The fork server is one helper process per batch
process that imports all of that once and then ``fork()`` s one child per run: the child
is a fresh process like before (its own memory; a segfault, a hang or a kill takes
nothing else down), but it starts with the libraries already loaded.

Protocol (JSON lines over the server's stdin/stdout):

* request ``{"id", "spec", "env", "cwd"}``: fork a child that takes the parent's
  environment ``env`` and working directory ``cwd``, writes everything it prints to a
  log file, solves ``spec`` (:func:`hrm_opt.apps.batch.executors.run_payload`) and
  writes the result JSON to a result file (written then renamed);
* replies ``{"id", "pid", "log", "result"}`` once forked (or ``{"id", "error"}``), and
  ``{"id", "status"}`` (the raw :func:`os.waitpid` status) once the child has exited.
  The client reads and removes the two files; both live in a folder of the server's,
  removed when the server ends, so a killed batch leaves nothing behind.

Each child leads its own session (the batch kills it with :func:`os.killpg`) and is
killed by the kernel when the server dies; the server exits, killing its children,
when its stdin closes (the batch process ended, however it ended).

Where ``fork`` is unavailable (not POSIX), or with the environment variable
``HRM_OPT_BATCH_START=exec``, :mod:`hrm_opt.apps.batch.executors` starts a new
interpreter per run instead.
"""

from __future__ import annotations

import importlib
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading

__all__ = ["ForkServer", "fork_server", "PRELOAD", "START_ENV"]

#: environment variable choosing how runs start: ``fork`` (default where possible) or ``exec``
START_ENV = "HRM_OPT_BATCH_START"

#: modules the server imports before forking (what a run needs; import errors are ignored)
PRELOAD = (
    "numpy",
    "scipy.sparse",
    "pinocchio",
    "coal",
    "casadi",
    "qpsolvers",
    "hrm_opt.problem.problem",
    "hrm_opt.problem.families",
    "hrm_opt.methods.solve",
    "hrm_opt.methods.registry",
    "hrm_opt.apps.batch.executors",
)


# ---------------------------------------------------------------- the server process
def _preload() -> None:
    from hrm_opt.methods import registry

    for name in PRELOAD + registry.BUILTIN_MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # an optional library: the child imports (and reports) it itself
            pass


def _child(request: dict, reply_fd: int, server_pid: int) -> None:
    """In the forked child: become the run's process, solve, write the result; never returns."""
    code = 1
    try:
        from hrm_opt.apps.batch.executors import _die_with_parent, run_payload

        _die_with_parent()
        if os.getppid() != server_pid:  # the server died before the line above: so do we
            os._exit(1)
        os.close(reply_fd)  # only the server answers the batch
        os.setsid()
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        os.environ.clear()
        os.environ.update(request["env"])
        os.chdir(request["cwd"])
        fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        sys.stdout = os.fdopen(1, "w", buffering=1)
        sys.stderr = os.fdopen(2, "w", buffering=1)
        text = run_payload(request["spec"])
        tmp = request["result"] + ".part"
        with open(tmp, "w") as fh:
            fh.write(text)
        os.replace(tmp, request["result"])
        code = 0
    except BaseException:  # noqa: BLE001 - whatever it was, it goes to the run's log
        try:
            import traceback

            traceback.print_exc()
        except BaseException:  # noqa: BLE001
            pass
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:  # noqa: BLE001
            pass
        os._exit(code)


def server_main() -> int:
    """Entry point of the server process (``python -m hrm_opt.apps.batch.forkserver``)."""
    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # whatever a library prints goes to stderr, never into the replies
    sys.stdout = sys.stderr
    _preload()
    folder = tempfile.mkdtemp(prefix="hrm-opt-forkserver-")
    try:
        _serve(out, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


def _serve(out, folder: str) -> None:
    children: dict[int, object] = {}  # pid -> request id
    server_pid = os.getpid()
    stdin = sys.stdin.buffer
    buf = b""
    out.write(json.dumps({"ready": True}) + "\n")
    while True:
        # reap first: exits are reported promptly, whatever else happens
        while children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                break
            if pid == 0:
                break
            rid = children.pop(pid, None)
            if rid is not None:
                out.write(json.dumps({"id": rid, "status": status}) + "\n")
        ready, _, _ = select.select([stdin], [], [], 0.01 if children else 0.5)
        if not ready:
            continue
        chunk = os.read(stdin.fileno(), 1 << 16)
        if not chunk:  # the batch process is gone: so are its runs
            for pid in children:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except OSError:
                    pass
            return
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            if not line.strip():
                continue
            request = json.loads(line)
            base = os.path.join(folder, str(request["id"]))
            request["log"], request["result"] = base + ".log", base + ".json"
            try:
                pid = os.fork()
            except OSError as exc:
                out.write(json.dumps({"id": request["id"], "error": str(exc)}) + "\n")
                continue
            if pid == 0:
                _child(request, out.fileno(), server_pid)  # never returns
            children[pid] = request["id"]
            reply = {"id": request["id"], "pid": pid, "log": request["log"]}
            out.write(json.dumps({**reply, "result": request["result"]}) + "\n")


# ---------------------------------------------------------------- the client (batch side)
class _Waiter:
    def __init__(self):
        self.event = threading.Event()
        self.pid: int | None = None
        self.status: int | None = None
        self.error: str | None = None
        self.log: str = ""
        self.result: str = ""
        self.forked = threading.Event()


class ForkServer:
    """The batch side of one fork server process; thread-safe.

    Use :func:`fork_server` for the process-wide instance.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._waiters: dict[int, _Waiter] = {}
        self._next = 0

    def _ensure(self) -> subprocess.Popen:
        if self._proc is not None and self._proc.poll() is None:
            return self._proc
        for w in self._waiters.values():  # a dead server's runs are lost
            w.error = w.error or "the fork server died"
            w.forked.set()
            w.event.set()
        self._waiters.clear()
        proc = subprocess.Popen(
            [sys.executable, "-m", __name__],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # a Ctrl-C of the batch is handled by the batch
        )
        first = proc.stdout.readline()
        if not first:
            raise OSError("the fork server did not start")
        self._proc = proc
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()
        return proc

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            with self._lock:
                w = self._waiters.get(msg.get("id"))
                if w is None:
                    continue
                if "pid" in msg:
                    w.pid, w.log, w.result = msg["pid"], msg["log"], msg["result"]
                    w.forked.set()
                elif "error" in msg:
                    w.error = msg["error"]
                    w.forked.set()
                    w.event.set()
                    self._waiters.pop(msg["id"], None)
                elif "status" in msg:
                    w.status = msg["status"]
                    w.event.set()
                    self._waiters.pop(msg["id"], None)
        with self._lock:  # the server ended: wake whoever still waits
            for w in self._waiters.values():
                w.error = w.error or "the fork server died"
                w.forked.set()
                w.event.set()
            self._waiters.clear()

    def start(self, spec: dict) -> _Waiter:
        """Fork a child for one run; returns its waiter (``pid``, ``log`` and ``result``
        set once forked; ``event`` set, with ``status`` or ``error``, once it ended).

        Raises
        ------
        OSError
            The server cannot be started or did not fork.
        """
        with self._lock:
            proc = self._ensure()
            self._next += 1
            rid = self._next
            w = _Waiter()
            self._waiters[rid] = w
            request = {
                "id": rid,
                "spec": spec,
                "env": dict(os.environ),
                "cwd": os.getcwd(),
            }
            try:
                proc.stdin.write((json.dumps(request) + "\n").encode())
                proc.stdin.flush()
            except (OSError, ValueError) as exc:
                self._waiters.pop(rid, None)
                raise OSError(f"the fork server does not answer ({exc})") from None
        if not w.forked.wait(30.0) or w.pid is None:
            raise OSError(w.error or "the fork server did not fork within 30 s")
        return w

    def close(self) -> None:
        """Stop the server (its running children are killed)."""
        with self._lock:
            proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            try:
                proc.stdin.close()
                proc.wait(5.0)
            except (OSError, subprocess.TimeoutExpired):
                proc.kill()


_SERVER: ForkServer | None = None
_SERVER_LOCK = threading.Lock()


def fork_server() -> ForkServer | None:
    """The process-wide fork server, or None where runs start a new interpreter instead
    (no ``fork``, or ``HRM_OPT_BATCH_START=exec``)."""
    global _SERVER
    if not hasattr(os, "fork") or os.environ.get(START_ENV, "fork").lower() == "exec":
        return None
    with _SERVER_LOCK:
        if _SERVER is None:
            _SERVER = ForkServer()
        return _SERVER


if __name__ == "__main__":
    sys.exit(server_main())
