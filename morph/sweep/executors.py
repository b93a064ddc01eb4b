"""Executors: where jobs run. ``local`` (a pool of subprocesses) or ``ray`` (one Ray task a run).

Both have the same four methods: :meth:`submit` a job, :meth:`wait_any` for at least one to
finish, :meth:`interrupt` the running ones (a graceful stop of the sweep), :meth:`close`. The scheduler in :mod:`morph.sweep.runner` only talks to that interface;
a new executor is one new class and one entry of :data:`EXECUTORS`.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import subprocess
import threading
from collections.abc import Callable
from typing import Any, Protocol

from morph.sweep.jobs import Job, JobResult, run_job


class Executor(Protocol):
    """Runs jobs concurrently.

    ``slots`` is how many jobs it runs at once, or ``None`` when it schedules a queue of its own
    (a Ray cluster); the scheduler submits at most ``slots`` jobs at a time, so it, not the
    executor's queue, decides which due run starts next.
    """

    slots: int | None

    def submit(self, job: Job) -> None:
        """Queue ``job``; it starts when the executor has room."""

    def wait_any(self, timeout: float | None = None) -> list[JobResult]:
        """Block until at least one submitted job has finished, or ``timeout`` seconds have
        passed; return the finished ones (none on a timeout)."""

    def interrupt(self) -> None:
        """Ask every running job's program to stop (SIGTERM: it checkpoints and exits); their
        results still come from :meth:`wait_any`, marked ``interrupted``."""

    def close(self) -> None:
        """Cancel what has not started and release the workers."""


def default_workers() -> int:
    """The default concurrency: the number of CPUs of this machine."""
    return max(1, os.cpu_count() or 1)


class LocalExecutor:
    """A pool of ``workers`` threads, each supervising one subprocess of the training program.

    Each run is its own process, so a segfault or an out-of-memory kill fails that run only.

    Args:
        workers: number of runs at once (default: the CPU count).
    """

    def __init__(self, workers: int | None = None) -> None:
        workers = default_workers() if workers is None else workers
        if workers < 1:
            raise ValueError(f"workers must be >= 1; got {workers}")
        self.workers = workers
        self.slots: int | None = workers
        self._pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep")
        self._futures: dict[cf.Future[JobResult], str] = {}
        self._procs: dict[str, subprocess.Popen[bytes]] = {}
        self._lock = threading.Lock()
        self._stopping = False

    def submit(self, job: Job) -> None:
        """Queue ``job``."""
        self._futures[self._pool.submit(run_job, job, self._started)] = job.run_id

    def _started(self, run_id: str, proc: subprocess.Popen[bytes] | None) -> None:
        """Keep the running programs (:data:`morph.sweep.jobs.Started`); one that starts after
        :meth:`interrupt` is stopped at once."""
        with self._lock:
            if proc is None:
                self._procs.pop(run_id, None)
                return
            self._procs[run_id] = proc
            if self._stopping:
                proc.send_signal(signal.SIGTERM)

    def interrupt(self) -> None:
        """Send SIGTERM to every running program, and to any that starts from now on."""
        with self._lock:
            self._stopping = True
            for proc in self._procs.values():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)

    def wait_any(self, timeout: float | None = None) -> list[JobResult]:
        """Block until at least one job has finished (or ``timeout`` seconds have passed)."""
        if not self._futures:
            return []
        done, _ = cf.wait(list(self._futures), timeout=timeout, return_when=cf.FIRST_COMPLETED)
        results = []
        for fut in done:
            run_id = self._futures.pop(fut)
            try:
                results.append(fut.result())
            except Exception as exc:  # run_job catches its own errors; this is a bug guard
                results.append(JobResult(run_id, False, None, 0.0, f"executor error: {exc!r}"))
        return results

    def close(self) -> None:
        """Cancel queued jobs; running subprocesses are waited for."""
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._futures.clear()


def run_job_in_ray_task(job: Job) -> JobResult:
    """:func:`morph.sweep.jobs.run_job` as a Ray task, interruptible even where SIGINT is ignored.

    Ray cancels a running task gently by raising a KeyboardInterrupt through SIGINT. A worker
    started from a background shell (``nohup morph.sweep ... &``) inherits SIGINT ignored, and then
    that cancel does nothing: the program would run to its end after the sweep stopped. So the
    task restores Python's default SIGINT handler (a KeyboardInterrupt) while it runs.
    """
    restore = None
    in_main = threading.current_thread() is threading.main_thread()
    if in_main and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        restore = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run_job(job)
    finally:
        if restore is not None:
            signal.signal(signal.SIGINT, restore)


class RayExecutor:
    """Each run one Ray task asking for its ``cpus``/``gpus``; the task runs the subprocess.

    Args:
        workers: CPUs of the local Ray started when ``address`` is ``None`` (default: the CPU
            count); ignored when joining a cluster.
        address: a Ray cluster to join (``ray.init(address=...)``); the run root must then be a
            file system all nodes share.
        ray_init_kwargs: extra keyword arguments of ``ray.init``.
    """

    def __init__(
        self,
        workers: int | None = None,
        address: str | None = None,
        **ray_init_kwargs: Any,
    ) -> None:
        try:
            import ray
        except ImportError as err:
            raise ImportError(
                "the ray executor needs Ray: pip install 'ray[default]>=2.9' (or the 'ray' extra)"
            ) from err
        self._ray = ray
        # a cluster's size is not known here, so Ray queues; a local Ray has ``cpus`` slots
        self.slots: int | None = None
        if address is not None:
            ray.init(address=address, **ray_init_kwargs)
        else:
            cpus = default_workers() if workers is None else workers
            if cpus < 1:
                raise ValueError(f"workers must be >= 1; got {cpus}")
            kwargs = {"include_dashboard": False, **ray_init_kwargs}
            ray.init(num_cpus=cpus, **kwargs)
            self.slots = cpus
        self._remote = ray.remote(run_job_in_ray_task)
        self._refs: dict[Any, str] = {}
        self._interrupted: set[Any] = set()

    def submit(self, job: Job) -> None:
        """Start ``job`` as a task with ``num_cpus=job.cpus, num_gpus=job.gpus``."""
        ref = self._remote.options(num_cpus=job.cpus, num_gpus=job.gpus, max_retries=0).remote(job)
        self._refs[ref] = job.run_id

    def wait_any(self, timeout: float | None = None) -> list[JobResult]:
        """Block until at least one task has finished (or ``timeout`` seconds have passed)."""
        if not self._refs:
            return []
        ready, _ = self._ray.wait(list(self._refs), num_returns=1, timeout=timeout)
        results = []
        for ref in ready:
            run_id = self._refs.pop(ref)
            try:
                results.append(self._ray.get(ref))
            except Exception as exc:  # cancelled by interrupt(); the worker died, the node was lost
                if ref in self._interrupted:
                    error = f"interrupted (the sweep stopped): {exc!r}"
                    results.append(JobResult(run_id, False, None, 0.0, error, interrupted=True))
                else:
                    results.append(JobResult(run_id, False, None, 0.0, f"ray task error: {exc!r}"))
            self._interrupted.discard(ref)
        return results

    def interrupt(self) -> None:
        """Cancel every running task gently: the KeyboardInterrupt Ray raises in the task makes
        :func:`morph.sweep.jobs.run_job` forward SIGTERM to its program and wait for it."""
        for ref in list(self._refs):
            self._interrupted.add(ref)
            try:
                self._ray.cancel(ref, force=False)
            except Exception:  # already finished or lost: nothing to cancel
                pass

    def close(self) -> None:
        """Cancel unfinished tasks and shut the Ray connection down."""
        for ref in list(self._refs):
            try:
                self._ray.cancel(ref, force=True)
            except Exception:  # already finished or lost: nothing to cancel
                pass
        self._refs.clear()
        self._ray.shutdown()


EXECUTORS: dict[str, Callable[..., Executor]] = {"local": LocalExecutor, "ray": RayExecutor}
"""Executor factories by ``--executor`` name."""


def make_executor(name: str, *, workers: int | None = None, address: str | None = None) -> Executor:
    """Build the executor ``name`` (a key of :data:`EXECUTORS`)."""
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; expected one of {sorted(EXECUTORS)}")
    if name == "local":
        if address is not None:
            raise ValueError("--address is for the ray executor; the local executor runs here")
        return LocalExecutor(workers)
    return EXECUTORS[name](workers=workers, address=address)
