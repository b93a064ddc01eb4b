"""One run as a subprocess of the training program: what both executors execute.

The program runs as ``[sys.executable, "-m", program, *args]`` (``sys.executable`` of the process
that executes the job: the sweep itself, or a Ray worker), with its stdout and stderr appended to
``stdout.log`` and ``stderr.log`` in the run directory. A run fails when the program exits non-zero
or exits 0 without writing ``done.json``; the failure is written to ``error.txt`` (exit code and the
tail of this attempt's stderr). A crash of the program cannot take the sweep down. A program
stopped by SIGTERM, SIGINT or SIGHUP (:func:`morph.signals.was_stopped`) was interrupted, not
failed: no ``error.txt`` is written, so the next sweep resumes it from its checkpoint without
``--retry-failed``.

The program runs in a session of its own, so a Ctrl-C in the sweep's terminal reaches the sweep
only; the sweep forwards one SIGTERM to each running program (:meth:`Executor.interrupt
<morph.sweep.executors.Executor.interrupt>`), which checkpoints and exits.

A job owns its run directory while it runs: it takes the run's lock (:mod:`morph.run_lock`) before
it looks at or changes anything there and hands it to the program, which inherits the locked
descriptor. When another process holds the lock, the job does nothing and reports the run as in
progress elsewhere. Under the lock it decides from what is on disk, not from the plan: a run
finished meanwhile is not rerun, and a run that has gained a checkpoint is resumed, not restarted.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from morph.atomic import atomic_write_bytes, atomic_write_json
from morph.run_dir import (
    CHECKPOINT_FILE,
    CONFIG_FILE,
    DONE_FILE,
    EVAL_FILE,
    METRICS_FILE,
    remove_temporary_files,
)
from morph.run_lock import RunInUse, RunLock
from morph.signals import was_stopped

ERROR_FILE: str = "error.txt"
"""Written to the run directory when a run fails: the exit code and the stderr tail."""

SWEEP_FILE: str = "sweep.json"
"""Written to the run directory before the program starts: run id, hash input and command."""

STDOUT_FILE: str = "stdout.log"
"""The program's stdout, appended over attempts."""

STDERR_FILE: str = "stderr.log"
"""The program's stderr, appended over attempts."""

STDERR_TAIL_LINES: int = 40
"""Lines of stderr kept in ``error.txt`` and the index."""

STDERR_TAIL_CHARS: int = 4_000
"""Upper bound on the characters of that tail."""

STALE_FILES: tuple[str, ...] = (CONFIG_FILE, METRICS_FILE, EVAL_FILE)
"""Outputs of a failed attempt removed before a fresh start (it wrote no checkpoint)."""

PREVIOUS_ERROR_FILE: str = "error.previous.txt"
"""Where the ``error.txt`` of the attempt before the current one is kept."""

WAIT_POLL_S: float = 0.5
"""How long one wait for the program lasts before the job looks again (see :func:`_wait`)."""

THREAD_ENV_VARS: tuple[str, ...] = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""Set to the run's CPU count unless already set, so parallel runs do not oversubscribe cores."""


@dataclass(frozen=True)
class Job:
    """Everything needed to execute one run, picklable (Ray ships it to a worker).

    Attributes:
        run_id: the run id (``<experiment>/<stage>/<name>-<hash8>``).
        run_dir: absolute run directory.
        program: module run as ``python -m program``.
        args: the program's arguments.
        cwd: working directory of the program (the sweep's, so relative paths keep their meaning).
        env: extra environment variables.
        cpus: CPUs requested (sets the thread variables and the Ray ``num_cpus``).
        gpus: GPUs requested (the Ray ``num_gpus``).
        fresh: planned as a start from scratch (not ``--resume``): outputs of an earlier failed
            attempt (:data:`STALE_FILES`) are removed first, since the program refuses a directory
            that already holds a run; its logs are kept and its ``error.txt`` becomes
            ``error.previous.txt``. A fresh job whose run has a checkpoint by the time it holds the
            lock is resumed instead (``--resume`` appended).
        metadata: written to ``sweep.json`` before the program starts.
    """

    run_id: str
    run_dir: str
    program: str
    args: tuple[str, ...]
    cwd: str
    env: Mapping[str, str] = field(default_factory=dict)
    cpus: float = 1.0
    gpus: float = 0.0
    fresh: bool = True
    metadata: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class JobResult:
    """How a job ended.

    Attributes:
        run_id: the job's run id.
        ok: whether the program exited 0 and wrote ``done.json``.
        exit_code: the program's exit code (``None`` if it never started).
        wall_time_s: seconds from start to exit.
        error: ``None`` on success; else the exit code and the stderr tail.
        elsewhere: non-empty when another process had the run: "run DIR is in use by pid N"
            (``ok`` False, nothing done), or that it was found finished (``ok`` True).
        interrupted: the program was stopped by SIGTERM, SIGINT or SIGHUP (``ok`` False,
            ``error`` says how); it resumes in the next sweep.
    """

    run_id: str
    ok: bool
    exit_code: int | None
    wall_time_s: float
    error: str | None = None
    elsewhere: str = ""
    interrupted: bool = False


Started = Callable[[str, "subprocess.Popen[bytes] | None"], None]
"""Told the run id and the program's process when it starts, and ``None`` when it has ended
(the local executor keeps the running processes, to forward a stop to them)."""


def _tail(path: Path, offset: int) -> str:
    try:
        with path.open("rb") as f:
            f.seek(offset)
            data = f.read()
    except OSError:
        return ""
    lines = data.decode(errors="replace").splitlines()[-STDERR_TAIL_LINES:]
    return "\n".join(lines)[-STDERR_TAIL_CHARS:]


def run_job(job: Job, started: Started | None = None) -> JobResult:
    """Execute ``job`` and record its outcome in the run directory; never raises for a failed run.

    Args:
        job: the run.
        started: called with the program's process once it runs and with ``None`` once it ended.

    Returns:
        The :class:`JobResult`; a failure is also written to ``error.txt``.
    """
    run_dir = Path(job.run_dir)
    start = time.monotonic()
    lock = RunLock(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock.acquire()
    except RunInUse as busy:
        return JobResult(job.run_id, False, None, 0.0, elsewhere=str(busy))
    except OSError as exc:
        error = f"could not lock the run directory: {type(exc).__name__}: {exc}"
        return JobResult(job.run_id, False, None, 0.0, error)
    try:
        return _run_locked(job, run_dir, lock, start, started)
    finally:
        lock.release()


def _run_locked(
    job: Job, run_dir: Path, lock: RunLock, start: float, started: Started | None
) -> JobResult:
    """:func:`run_job` once the run's lock is held."""
    if (run_dir / DONE_FILE).exists():
        return JobResult(job.run_id, True, None, 0.0, elsewhere="found finished")
    args = job.args
    fresh = job.fresh and not (run_dir / CHECKPOINT_FILE).exists()
    if not fresh and "--resume" not in args:
        args = (*args, "--resume")
    try:
        remove_temporary_files(run_dir, (SWEEP_FILE, ERROR_FILE))
        if (run_dir / ERROR_FILE).exists():
            os.replace(run_dir / ERROR_FILE, run_dir / PREVIOUS_ERROR_FILE)
        if fresh:
            for name in STALE_FILES:
                (run_dir / name).unlink(missing_ok=True)
        command = [sys.executable, "-m", job.program, *args]
        atomic_write_json(run_dir / SWEEP_FILE, {**job.metadata, "command": command})
        env = dict(os.environ)
        env.update(job.env)
        env.update(lock.child_env())
        for var in THREAD_ENV_VARS:
            if var not in job.env and var not in os.environ:
                env[var] = str(max(1, int(job.cpus)))
        stderr_path = run_dir / STDERR_FILE
        offset = stderr_path.stat().st_size if stderr_path.exists() else 0
        pass_fds = () if lock.fd is None else (lock.fd,)
        with (run_dir / STDOUT_FILE).open("ab") as out, stderr_path.open("ab") as err:
            proc = subprocess.Popen(
                command,
                stdout=out,
                stderr=err,
                env=env,
                cwd=job.cwd,
                pass_fds=pass_fds,
                start_new_session=True,
            )
            returncode = _wait(proc, job.run_id, started)
        wall = time.monotonic() - start
        if was_stopped(returncode):
            error = f"interrupted (exit code {returncode}): resumes in the next sweep"
            return JobResult(job.run_id, False, returncode, wall, error, interrupted=True)
        if returncode != 0:
            tail = _tail(stderr_path, offset)
            error = f"exit code {returncode}\n{tail}".rstrip()
        elif not (run_dir / DONE_FILE).exists():
            error = f"exit code 0 but {DONE_FILE} was not written\n{_tail(stderr_path, offset)}".rstrip()
        else:
            return JobResult(job.run_id, True, 0, wall)
        exit_code: int | None = returncode
    except Exception as exc:  # an OSError launching it, a full disk: still one failed run
        wall = time.monotonic() - start
        error = f"could not run the program: {type(exc).__name__}: {exc}"
        exit_code = None
    try:
        atomic_write_bytes(run_dir / ERROR_FILE, (error + "\n").encode())
    except OSError:
        pass
    return JobResult(job.run_id, False, exit_code, wall, error)


def _wait(proc: subprocess.Popen[bytes], run_id: str, started: Started | None) -> int:
    """Wait for the program; on a KeyboardInterrupt here (a Ray task cancelled by the sweep),
    forward SIGTERM to it, so it checkpoints, and wait for it to exit."""
    if started is not None:
        started(run_id, proc)
    try:
        try:
            while True:  # in short waits: Ray delivers its KeyboardInterrupt between bytecodes
                try:
                    return proc.wait(timeout=WAIT_POLL_S)
                except subprocess.TimeoutExpired:
                    continue
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGTERM)
            return proc.wait()
    finally:
        if started is not None:
            started(run_id, None)
