"""Where batch runs execute: a fresh worker process per run, locally or on Dask.

Every run is solved in its own process, which writes ``{"result": ..., "versions": ...}``
as JSON. A worker that segfaults, is killed, or exceeds the timeout therefore takes
nothing else down: :func:`run_in_subprocess` turns it into a result of status ``error``
with a message ("worker died with signal 11 (SIGSEGV)", "timed out after 30 s") and the
batch goes on. On POSIX the process is forked from a server that has the libraries
imported already (:mod:`hrm_opt.apps.batch.forkserver`, saving 0.5-1 s per run);
elsewhere, or with ``HRM_OPT_BATCH_START=exec``, it is a new interpreter
(``python -m hrm_opt.apps.batch.executors``) that reads the spec on stdin and writes
the result on stdout.

Two executors share the :class:`Executor` interface (``run(specs)`` yields one outcome
per spec, in the order they finish):

:class:`LocalExecutor`
    A pool of ``workers`` threads on this machine, each waiting on one worker process.
:class:`DaskExecutor`
    ``distributed`` futures: each task launches the same worker process on the Dask
    worker (so a crash stays contained there too), on a scheduler at an address or on a
    ``LocalCluster`` started for the batch. Remote workers need hrm_opt installed and
    the problems' mesh files at the same paths.

A run spec is a JSON-ready dict: ``run_id``, ``problem`` (name), ``source``, ``text``
(the problem's TOML), ``base_dir`` (folder for relative paths, or None), ``method``,
``options`` (dict, on top of the problem's ``[methods.<method>]`` table) and ``seed``.
An outcome is a dict: ``run_id``, ``result`` (:meth:`Result.to_dict`), ``host``,
``versions``, ``started_at``, ``finished_at`` (ISO 8601 UTC) and ``wall_time_s``.

Test hook: the environment variable :data:`FAULT_ENV`, read by the worker process only,
is a comma-separated list of ``action:selector``; ``action`` is ``segv`` (the worker
kills itself with SIGSEGV), ``sleep`` (it sleeps for an hour), ``exit`` (it exits with
status 3) or ``raise`` (the solve raises); ``selector`` is a method name, ``seed=N`` or
a prefix (at least 4 characters) of the run id.
"""

from __future__ import annotations

import json
import logging
import os
import platform
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterable, Iterator
from datetime import datetime, timezone

from hrm_opt._version import __version__
from hrm_opt.apps.batch.forkserver import fork_server
from hrm_opt.exceptions import BadInputError

__all__ = [
    "Executor",
    "LocalExecutor",
    "DaskExecutor",
    "make_executor",
    "run_in_subprocess",
    "library_versions",
    "FAULT_ENV",
]

log = logging.getLogger(__name__)

#: Environment variable of the test-only fault hook (see the module docstring).
FAULT_ENV = "HRM_OPT_BATCH_FAULT"
#: Seconds a Dask scheduler address gets to answer.
DASK_CONNECT_TIMEOUT_S = 6.0

_WORKER_MODULE = "hrm_opt.apps.batch.executors"
_DISTRIBUTIONS = {"numpy": "numpy", "pinocchio": "pin", "coal": "coal", "casadi": "casadi"}


def library_versions() -> dict:
    """Versions of hrm_opt, Python and the numerical libraries (None when missing)."""
    from importlib import metadata

    out = {"hrm_opt": __version__, "python": platform.python_version()}
    for module, dist in _DISTRIBUTIONS.items():
        version = None
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            mod = sys.modules.get(module)
            version = getattr(mod, "__version__", None)
        out[module] = version
    return out


def _utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _error_result(spec: dict, message: str) -> dict:
    from hrm_opt.result import Result, Status

    return Result(
        problem=spec["problem"],
        method=spec["method"],
        status=Status.ERROR,
        message=message,
        seed=int(spec["seed"]),
    ).to_dict()


def error_outcome(spec: dict, message: str, **extra) -> dict:
    """An outcome of status ``error`` for a run that produced no result."""
    out = {
        "run_id": spec["run_id"],
        "result": _error_result(spec, message),
        "host": socket.gethostname(),
        "versions": library_versions(),
        "started_at": _utc_now(),
        "finished_at": _utc_now(),
        "wall_time_s": float("nan"),
    }
    out.update(extra)
    return out


# ---------------------------------------------------------------- one run, one process
_LIVE: set = set()  # subprocess.Popen or _Forked
_LIVE_LOCK = threading.Lock()


def _kill(proc) -> None:
    """Kill a worker and whatever it started (it leads its own session)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:  # not (yet) a session leader, or gone
        pass
    try:
        proc.kill()
    except OSError:
        pass


class _Forked:
    """A forked worker, as :func:`_kill` and :func:`kill_running` see it."""

    def __init__(self, pid: int):
        self.pid = pid

    def kill(self) -> None:
        os.kill(self.pid, signal.SIGKILL)


def kill_running() -> None:
    """Kill every worker process this process started and has not reaped yet."""
    with _LIVE_LOCK:
        procs = list(_LIVE)
    for proc in procs:
        _kill(proc)


def _tail(text: bytes, n: int = 1) -> str:
    lines = [ln.strip() for ln in text.decode(errors="replace").splitlines() if ln.strip()]
    return " | ".join(lines[-n:])


def run_in_subprocess(spec: dict, timeout: float | None = None) -> dict:
    """Solve one run spec in a fresh worker process; never raises.

    Parameters
    ----------
    spec : dict
        A run spec (see the module docstring).
    timeout : float, optional
        Wall-clock limit of the worker process, start-up included [s].

    Returns
    -------
    dict
        The outcome; ``result["status"] == "error"`` with a message when the worker
        died, timed out or wrote no result.
    """
    started, t0 = _utc_now(), time.perf_counter()
    host = socket.gethostname()

    def done(result: dict, versions: dict | None = None) -> dict:
        return {
            "run_id": spec["run_id"],
            "result": result,
            "host": host,
            "versions": versions or library_versions(),
            "started_at": started,
            "finished_at": _utc_now(),
            "wall_time_s": time.perf_counter() - t0,
        }

    server = fork_server()
    if server is not None:
        try:
            return _run_forked(server, spec, timeout, t0, done)
        except OSError as exc:  # no server: a new interpreter for this run
            log.warning("batch: %s; starting a new interpreter for the run", exc)
    try:
        payload = json.dumps(spec).encode()
        proc = subprocess.Popen(
            [sys.executable, "-m", _WORKER_MODULE],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
    except Exception as exc:  # a run spec or a machine that cannot start a process
        return done(_error_result(spec, f"cannot start the worker process ({exc})"))
    with _LIVE_LOCK:
        _LIVE.add(proc)
    try:
        try:
            out, err = proc.communicate(payload, timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill(proc)
            proc.communicate()
            return done(_error_result(spec, f"timed out after {timeout:g} s"))
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)
        rc = proc.returncode
        if rc < 0:
            try:
                name = f" ({signal.Signals(-rc).name})"
            except ValueError:
                name = ""
            return done(_error_result(spec, f"worker died with signal {-rc}{name}"))
        if rc != 0:
            why = _tail(err)
            return done(
                _error_result(spec, f"worker exited with status {rc}" + (f": {why}" if why else ""))
            )
        try:
            data = json.loads(out)
            return done(data["result"], data.get("versions"))
        except (ValueError, KeyError, TypeError):
            why = _tail(err) or "no output"
            return done(_error_result(spec, f"worker wrote no result ({why})"))
    except Exception as exc:  # never let one run end the batch
        _kill(proc)
        return done(_error_result(spec, f"internal error of the executor: {exc!r}"))


def _run_forked(server, spec: dict, timeout: float | None, t0: float, done) -> dict:
    """One run in a child of the fork server (see :func:`run_in_subprocess`).

    Raises
    ------
    OSError
        The fork server could not start the run (the caller falls back to a new
        interpreter); once the child runs, every outcome is a result.
    """
    waiter = server.start(spec)
    log_path, result_path = waiter.log, waiter.result
    try:
        child = _Forked(waiter.pid)
        with _LIVE_LOCK:
            _LIVE.add(child)
        try:
            left = None if timeout is None else max(0.0, timeout - (time.perf_counter() - t0))
            if not waiter.event.wait(left):
                _kill(child)
                waiter.event.wait(10.0)
                return done(_error_result(spec, f"timed out after {timeout:g} s"))
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(child)
        if waiter.status is None:
            return done(_error_result(spec, f"worker lost ({waiter.error})"))
        status = waiter.status
        if os.WIFSIGNALED(status):
            sig = os.WTERMSIG(status)
            try:
                name = f" ({signal.Signals(sig).name})"
            except ValueError:
                name = ""
            return done(_error_result(spec, f"worker died with signal {sig}{name}"))
        err = _read_bytes(log_path)
        rc = os.WEXITSTATUS(status) if os.WIFEXITED(status) else -1
        if rc != 0:
            why = _tail(err)
            return done(
                _error_result(spec, f"worker exited with status {rc}" + (f": {why}" if why else ""))
            )
        try:
            data = json.loads(_read_bytes(result_path))
            return done(data["result"], data.get("versions"))
        except (ValueError, KeyError, TypeError):
            why = _tail(err) or "no output"
            return done(_error_result(spec, f"worker wrote no result ({why})"))
    finally:
        for path in (log_path, result_path, result_path + ".part"):
            try:
                os.unlink(path)
            except OSError:
                pass


def _read_bytes(path: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return b""


# ---------------------------------------------------------------- the worker process
def _die_with_parent() -> None:
    """Ask Linux to kill this worker when the thread that started it goes away."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _fault(spec: dict) -> None:
    text = os.environ.get(FAULT_ENV, "")
    for item in filter(None, (s.strip() for s in text.split(","))):
        action, _, sel = item.partition(":")
        hit = sel == spec["method"] or sel == f"seed={spec['seed']}"
        hit = hit or (len(sel) >= 4 and str(spec["run_id"]).startswith(sel))
        if not hit:
            continue
        if action == "segv":
            os.kill(os.getpid(), signal.SIGSEGV)
            time.sleep(10)
        elif action == "sleep":
            time.sleep(3600)
        elif action == "exit":
            os._exit(3)
        elif action == "raise":
            raise RuntimeError(f"fault injected by {FAULT_ENV}")


def _solve(spec: dict) -> dict:
    import importlib
    from pathlib import Path

    from hrm_opt.methods import solve
    from hrm_opt.problem.problem import parse_problem

    base = spec.get("base_dir")
    problem = parse_problem(
        spec["text"], source=spec["source"], base_dir=Path(base) if base else None
    )
    if spec.get("method_module"):  # registers the method (a plugin's, too)
        importlib.import_module(spec["method_module"])
    options = problem.method_options(spec["method"])
    options.update(spec.get("options") or {})
    return solve(problem, spec["method"], seed=int(spec["seed"]), options=options).to_dict()


def worker_main() -> int:
    """Entry point of ``python -m hrm_opt.apps.batch.executors``: one spec on stdin, one result out.

    Anything the libraries print on stdout is sent to stderr, so stdout carries the
    result JSON only. Exit status 0 whenever a result was written (also for ``error``).
    """
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    _die_with_parent()
    out.write(run_payload(json.loads(sys.stdin.read())))
    out.flush()
    return 0


def run_payload(spec: dict) -> str:
    """Solve one run spec in this (worker) process: the JSON text of ``{"result",
    "versions"}``; bad input and internal errors are results of status ``error``."""
    try:
        _fault(spec)
        result = _solve(spec)
    except BadInputError as exc:
        result = _error_result(spec, f"bad input: {exc}")
    except Exception as exc:
        result = _error_result(spec, f"internal error: {type(exc).__name__}: {exc}")
        result["stats"] = {"traceback": "".join(traceback.format_exception(exc))}
    return json.dumps({"result": result, "versions": library_versions()}, default=str)


# ---------------------------------------------------------------- executors
class Executor:
    """Runs specs and yields their outcomes as they finish (see the module docstring).

    Attributes
    ----------
    name : str
        ``"local"`` or ``"dask"`` (for messages).
    workers : int
        Runs in flight at a time (for a remote Dask scheduler: its worker count).
    timeout : float or None
        Wall-clock limit per run [s].
    """

    name = "executor"

    def __init__(self, workers: int = 1, timeout: float | None = None):
        self.workers = int(workers)
        self.timeout = timeout

    def run(self, specs: Iterable[dict]) -> Iterator[dict]:  # pragma: no cover - abstract
        """Yield one outcome per spec, in completion order; closing the iterator cancels
        the runs not yet finished and kills their worker processes.

        ``specs`` is consumed lazily, in the thread iterating the outcomes: the next spec
        is taken when a worker is free (at most :attr:`workers` in flight), so the
        caller's iterator can claim each run just before it starts (see
        :meth:`hrm_opt.apps.batch.store.ResultStore.claim`)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the executor's resources (a Dask client, a local cluster)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalExecutor(Executor):
    """``workers`` threads on this machine, each running one worker process at a time.

    Parameters
    ----------
    workers : int
        Worker processes at a time (default ``os.cpu_count()``).
    timeout : float, optional
        Wall-clock limit per run [s].
    """

    name = "local"

    def __init__(self, workers: int | None = None, timeout: float | None = None):
        super().__init__(workers or os.cpu_count() or 1, timeout)

    def run(self, specs: Iterable[dict]) -> Iterator[dict]:
        from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

        pool = ThreadPoolExecutor(self.workers, thread_name_prefix="hrm-opt-batch")
        todo, running = iter(specs), set()

        def fill() -> None:  # in the caller's thread: a spec is taken when a worker is free
            while len(running) < self.workers:
                spec = next(todo, None)
                if spec is None:
                    return
                running.add(pool.submit(run_in_subprocess, spec, self.timeout))

        try:
            fill()
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                running.difference_update(finished)
                fill()
                for fut in finished:
                    yield fut.result()
        finally:
            for fut in running:
                fut.cancel()
            kill_running()
            pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """Dask ``distributed`` futures, each launching one worker process on a Dask worker.

    Parameters
    ----------
    address : str
        A scheduler address (``tcp://host:8786``) or ``"local"`` to start a
        ``LocalCluster`` of ``workers`` single-threaded worker processes.
    workers : int, optional
        Size of the local cluster (default ``os.cpu_count()``); ignored for an address.
    timeout : float, optional
        Wall-clock limit per run [s], enforced on the Dask worker.
    connect_timeout : float
        Seconds the scheduler gets to answer [s]. Default :data:`DASK_CONNECT_TIMEOUT_S`.

    Raises
    ------
    BadInputError
        ``distributed`` is not installed, or the scheduler does not answer.
    """

    name = "dask"

    def __init__(
        self,
        address: str,
        workers: int | None = None,
        timeout: float | None = None,
        connect_timeout: float = DASK_CONNECT_TIMEOUT_S,
    ):
        try:
            import distributed
        except ImportError:
            raise BadInputError(
                "--dask needs the distributed package: pip install 'dask[distributed]'",
                field="--dask",
            ) from None
        super().__init__(workers or os.cpu_count() or 1, timeout)
        self.address = address
        self._cluster = None
        if address == "local":
            try:
                self._cluster = distributed.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            except Exception as exc:  # e.g. a main script without a __main__ guard
                raise BadInputError(
                    f"cannot start a local Dask cluster ({type(exc).__name__}: {exc}); a script "
                    "that starts one needs an `if __name__ == '__main__':` guard",
                    field="--dask",
                ) from None
            self._client = distributed.Client(self._cluster, timeout=connect_timeout)
        else:
            try:
                self._client = distributed.Client(address, timeout=connect_timeout)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise BadInputError(
                    f"cannot reach a Dask scheduler at {address!r} ({reason})", field="--dask"
                ) from None
            n = len(self._client.scheduler_info().get("workers", {}))
            self.workers = n or self.workers

    def run(self, specs: Iterable[dict]) -> Iterator[dict]:
        from distributed import as_completed

        try:
            from distributed import KilledWorker
        except ImportError:  # pragma: no cover - older distributed
            from distributed.scheduler import KilledWorker

        todo, futures = iter(specs), {}

        def submit() -> list:  # a spec is taken when a worker is free (see Executor.run)
            spec = next(todo, None)
            if spec is None:
                return []
            fut = self._client.submit(
                run_in_subprocess,
                spec,
                self.timeout,
                key=f"hrm-opt-run-{spec['run_id']}",
                pure=False,
                retries=0,
            )
            futures[fut.key] = (fut, spec)
            return [fut]

        first = [f for _ in range(self.workers) for f in submit()]
        try:
            stream = as_completed(first)
            for fut in stream:
                spec = futures.pop(fut.key)[1]
                for nxt in submit():
                    stream.add(nxt)
                try:
                    yield fut.result()
                except KilledWorker as exc:
                    yield error_outcome(spec, f"Dask worker died ({exc})")
                except Exception as exc:
                    yield error_outcome(spec, f"Dask task failed: {type(exc).__name__}: {exc}")
        finally:
            self._client.cancel([f for f, _ in futures.values()])

    def close(self) -> None:
        try:
            self._client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()


def make_executor(
    dask: str | None = None, workers: int | None = None, timeout: float | None = None
) -> Executor:
    """:class:`DaskExecutor` when ``dask`` is an address or ``"local"``, else
    :class:`LocalExecutor`."""
    if dask:
        return DaskExecutor(dask, workers, timeout)
    return LocalExecutor(workers, timeout)


if __name__ == "__main__":
    sys.exit(worker_main())
