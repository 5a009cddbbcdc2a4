"""One pluggable executor for every fan-out in the project (CMA-ES populations, evaluation grids, seeds).

``make_executor("serial")`` runs tasks in-process, in order (deterministic tests); ``"local"`` uses a pool of
worker processes; ``"ray"`` uses ``ray.util.multiprocessing.Pool`` (``ray_address`` joins a running cluster;
without it a local Ray instance starts).  All three expose ``map(fn, tasks) -> list`` with results in task
order, so the same seeds give the same numbers whichever executor ran them.  ``fn`` must be a picklable
top-level function and every task must carry its own seed.

A worker that dies does not lose the study: the pool (local or Ray) is rebuilt and the unfinished tasks are
retried (``retries`` times, each retry said in one line on stderr) before the error propagates; results already
computed are kept.  Local workers die with their parent (Linux: ``PR_SET_PDEATHSIG``), so a killed study leaves
no process behind.  A local Ray instance (started by the executor, not a cluster it joined) outlives a driver
killed by a signal it cannot catch; a small reaper process waits for the driver and then ends that instance's
processes (:func:`start_ray_reaper`).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from cpgbench.errors import CpgbenchError

EXECUTORS = ("serial", "local", "ray")


class SerialExecutor:
    kind = "serial"
    workers = 0

    def map(self, fn: Callable, tasks: Iterable, progress: Callable[[int, Any], None] | None = None) -> list:
        out = []
        for i, t in enumerate(tasks):
            out.append(fn(t))
            if progress:
                progress(i, out[-1])
        return out

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def die_with_parent() -> None:
    """Ask the kernel to end this process when its parent dies (Linux; elsewhere nothing), so that a killed
    command leaves no worker behind."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before the request took effect
        os._exit(1)


def _init_worker() -> None:
    import torch

    die_with_parent()
    torch.set_num_threads(1)


def _noop(x):
    return x


class _RetryingExecutor(SerialExecutor):
    """The retry loop both pools share: results kept by task index, unfinished tasks rerun after a death."""

    retries = 2

    def _run(self, fn: Callable, items: list[tuple[int, Any]]):
        """Yield (index, result) for the (index, task) items, in any order."""
        raise NotImplementedError

    def _worker_died(self, exc: BaseException) -> bool:
        raise NotImplementedError

    def map(self, fn: Callable, tasks: Iterable, progress: Callable[[int, Any], None] | None = None) -> list:
        tasks = list(tasks)
        results: dict[int, Any] = {}
        for attempt in range(self.retries + 1):
            todo = [(i, t) for i, t in enumerate(tasks) if i not in results]
            try:
                for i, r in self._run(fn, todo):
                    results[i] = r
                    if progress:
                        progress(i, r)
                break
            except Exception as exc:
                if not self._worker_died(exc):
                    raise
                if attempt == self.retries:
                    raise CpgbenchError(f"{self.kind} workers died {self.retries + 1} times; "
                                        f"{len(results)}/{len(tasks)} tasks finished") from None
                print(f"warning: a {self.kind} worker died ({type(exc).__name__}); retrying the "
                      f"{len(tasks) - len(results)} unfinished tasks (retry {attempt + 1} of {self.retries})",
                      file=sys.stderr, flush=True)
        return [results[i] for i in range(len(tasks))]


class LocalExecutor(_RetryingExecutor):
    """A process pool (spawned workers, one torch thread each) that survives a worker's death."""

    kind = "local"

    def __init__(self, workers: int, retries: int = 2):
        self.workers = int(workers)
        self.retries = retries
        self._pool: cf.ProcessPoolExecutor | None = None

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                                initializer=_init_worker)
            # start every worker now (the pool spawns on demand), so that a study's first tasks don't wait
            list(self._pool.map(_noop, range(2 * self.workers)))
        return self._pool

    def _run(self, fn, items):
        pool = self._get_pool()
        futs = {pool.submit(fn, t): i for i, t in items}
        for f in cf.as_completed(futs):
            yield futs[f], f.result()

    def _worker_died(self, exc) -> bool:
        if isinstance(exc, cf.process.BrokenProcessPool):
            self._pool = None  # rebuild the pool for the retry
            return True
        return False

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


def process_name(pid: int) -> str | None:
    """The process's name (``/proc/<pid>/comm``), ``None`` when it is gone or there is no /proc."""
    try:
        with open(f"/proc/{pid}/comm") as f:
            return f.read()
    except OSError:
        return None


def process_tree(pids) -> set[int]:
    """``pids`` and every process descended from them (Linux: /proc; elsewhere ``pids`` alone)."""
    tree, grew = set(pids), os.path.isdir("/proc")
    while grew:
        grew = False
        for d in filter(str.isdigit, os.listdir("/proc")):
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if ppid in tree and int(d) not in tree:
                tree.add(int(d))
                grew = True
    return tree


def _reap(parent: int, pids: list[int]) -> None:
    """The reaper's body (:func:`start_ray_reaper`): while ``parent`` lives, note every process of ``pids``' trees
    once a second (Ray's agents are the raylet's children, orphaned once it ends); when it is gone, end each that is
    still the process it was (the same name; without /proc, the pids given)."""
    import time

    known: dict[int, str | None] = {}
    while os.getppid() == parent:
        for p in process_tree(pids) - set(known):
            known[p] = process_name(p)
        time.sleep(1.0)
    for p in pids:
        known.setdefault(p, process_name(p))
    proc = os.path.isdir("/proc")
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for p, name in known.items():
            if not proc or (name is not None and process_name(p) == name):
                try:
                    os.kill(p, sig)
                except OSError:
                    pass
        time.sleep(2)


def start_ray_reaper() -> subprocess.Popen | None:
    """Start a reaper for the local Ray instance this process started: when this process dies, however it dies,
    the instance's processes (GCS, raylet and its workers, dashboard, monitors) end too.  ``None`` where Ray's node
    does not say its processes (the reaper needs their pids)."""
    try:
        import ray

        node = ray._private.worker._global_node
        pids = [p.process.pid for procs in node.all_processes.values() for p in procs]
    except Exception:  # Ray's internals moved: no reaper rather than no executor
        return None
    if not pids:
        return None
    code = "import sys; from cpgbench.executor import _reap; _reap(int(sys.argv[1]), list(map(int, sys.argv[2:])))"
    return subprocess.Popen([sys.executable, "-c", code, str(os.getpid()), *map(str, pids)],
                            stdin=subprocess.DEVNULL, start_new_session=True)


class RayExecutor(_RetryingExecutor):
    """``ray.util.multiprocessing.Pool``: the process-pool interface on a Ray cluster (or a local instance)."""

    kind = "ray"

    def __init__(self, workers: int | None = None, ray_address: str | None = None, retries: int = 2):
        try:
            import ray
            from ray.util.multiprocessing import Pool
        except ImportError:
            raise CpgbenchError("the ray executor needs Ray: pip install 'cpgbench[ray]'") from None
        self.reaper = None
        if not ray.is_initialized():
            kw = {"address": ray_address} if ray_address else {"num_cpus": workers or os.cpu_count()}
            ray.init(ignore_reinit_error=True, log_to_driver=False, include_dashboard=False, **kw)
            if not ray_address:  # a local instance, this process's own: it must not outlive it
                self.reaper = start_ray_reaper()
        self.workers = workers or int(ray.cluster_resources().get("CPU", 1))
        self.retries = retries
        self._address = ray_address
        self._pool = Pool(processes=self.workers, ray_address=ray_address)

    def _run(self, fn, items):
        # Ray's Pool hands a dead actor's error back as the task's result: raise it, so the retry sees it
        for i, r in zip([i for i, _ in items], self._pool.imap(fn, [t for _, t in items])):
            if isinstance(r, BaseException):
                raise r
            yield i, r

    def _worker_died(self, exc) -> bool:  # a lost actor or node surfaces as one of Ray's errors
        died = type(exc).__name__ in ("RayActorError", "WorkerCrashedError", "NodeDiedError", "ActorDiedError",
                                      "ActorUnavailableError")
        if died:  # a fresh pool for the retry
            from ray.util.multiprocessing import Pool

            try:
                self._pool.terminate()
            except Exception:  # the old pool may be half gone
                pass
            self._pool = Pool(processes=self.workers, ray_address=self._address)
        return died

    def close(self) -> None:
        self._pool.close()


def make_executor(kind: str = "local", workers: int | None = None, ray_address: str | None = None):
    """``serial`` (also ``workers=0``), ``local`` (a process pool) or ``ray``."""
    if kind not in EXECUTORS:
        raise CpgbenchError(f"unknown executor {kind!r}; choose one of {', '.join(EXECUTORS)}")
    if workers is not None and workers < 0:
        raise CpgbenchError(f"workers must be >= 0, got {workers}")
    if kind == "serial" or (kind == "local" and workers == 0):
        return SerialExecutor()
    if kind == "local":
        return LocalExecutor(workers or os.cpu_count() or 1)
    return RayExecutor(workers, ray_address)


def chunks(seq: Sequence, n: int) -> list[Sequence]:
    """Split ``seq`` into ``n`` nearly equal consecutive chunks (no empty ones)."""
    n = max(1, min(n, len(seq)))
    k, m = divmod(len(seq), n)
    return [seq[i * k + min(i, m) : (i + 1) * k + min(i + 1, m)] for i in range(n)]
