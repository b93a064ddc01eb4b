"""Sweeps: a YAML grid of training runs, executed idempotently on a local pool or on Ray.

See :mod:`morph.sweep.schema` for the YAML schema, :mod:`morph.sweep.load` and
:mod:`morph.sweep.expand` for how a YAML becomes runs, :mod:`morph.sweep.runner` for what is rerun,
and ``docs/sweeps.md``. Command line: ``python -m morph.sweep baselines/NAME.yaml``.
"""

from morph.sweep.executors import EXECUTORS, LocalExecutor, RayExecutor, make_executor
from morph.sweep.index import STATUSES, RunRecord, read_index, write_index
from morph.sweep.jobs import Job, JobResult, run_job
from morph.sweep.load import load_sweep
from morph.sweep.runner import SweepStopped, plan, run_sweep
from morph.sweep.schema import InitFrom, Resources, RunSpec, SpecError, Sweep

__all__ = [
    "EXECUTORS",
    "STATUSES",
    "InitFrom",
    "Job",
    "JobResult",
    "LocalExecutor",
    "RayExecutor",
    "Resources",
    "RunRecord",
    "RunSpec",
    "SpecError",
    "Sweep",
    "SweepStopped",
    "load_sweep",
    "make_executor",
    "plan",
    "read_index",
    "run_job",
    "run_sweep",
    "write_index",
]
