"""Which ready run starts next: replicate-major, runs others start from first, then later stages."""

from __future__ import annotations

from pathlib import Path

from test_sweep_run import fake_yaml

from morph.run_dir import CHECKPOINT_FILE
from morph.sweep import load_sweep, run_sweep
from morph.sweep.jobs import Job, JobResult


class OneSlot:
    """An executor with ``slots`` slots that 'runs' a job by writing its checkpoint at once."""

    def __init__(self, slots: int | None = 1) -> None:
        self.slots = slots
        self.started: list[str] = []
        self.in_flight: list[Job] = []
        self.most_at_once = 0
        self.in_flight_args: list[str] = []

    def submit(self, job: Job) -> None:
        self.started.append(job.run_id)
        self.in_flight_args = list(job.args)
        self.in_flight.append(job)
        self.most_at_once = max(self.most_at_once, len(self.in_flight))

    def wait_any(self, timeout: float | None = None) -> list[JobResult]:
        job = self.in_flight.pop(0)
        Path(job.run_dir).mkdir(parents=True, exist_ok=True)
        Path(job.run_dir, CHECKPOINT_FILE).write_bytes(b"")  # what a fine-tune's start checks
        return [JobResult(job.run_id, True, 0, 0.0)]

    def interrupt(self) -> None:
        pass

    def close(self) -> None:
        pass


def short(run_id: str) -> str:
    """'exp/finetune/pretrained-s0-1a2b3c4d' -> 'finetune/pretrained-s0'."""
    stage, name = run_id.split("/")[1:]
    return f"{stage}/{name.rsplit('-', 1)[0]}"


def test_one_slot_runs_whole_seeds_in_turn(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0, 1]"))
    executor = OneSlot()
    records = run_sweep(sweep, tmp_path / "runs", executor, progress=False)
    assert {r.status for r in records} == {"done"}
    assert executor.most_at_once == 1
    # Seed 0 whole before seed 1; within a seed the pretraining goes first (a fine-tune waits for
    # it), its fine-tune right after it, the scratch baseline (which no run waits for) last.
    assert [short(r) for r in executor.started] == [
        "pretrain/gru-scratch-s0",
        "finetune/gru-pretrained-s0",
        "finetune/gru-scratch-s0",
        "pretrain/gru-scratch-s1",
        "finetune/gru-pretrained-s1",
        "finetune/gru-scratch-s1",
    ]


def test_an_interrupted_run_goes_before_a_fresh_one_of_its_stage(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0]"))
    root = tmp_path / "runs"
    scratch = next(s for s in sweep.runs if s.stage == "finetune" and "scratch" in s.name)
    pretrained = next(s for s in sweep.runs if "pretrained" in s.name)
    pretrain = next(s for s in sweep.runs if s.stage == "pretrain")
    for spec in (pretrain, pretrained):  # the pretraining finished; its fine-tune was cut short
        spec.run_dir(root).mkdir(parents=True)
        (spec.run_dir(root) / CHECKPOINT_FILE).write_bytes(b"")
    (pretrain.run_dir(root) / "done.json").write_text("{}")
    executor = OneSlot()
    run_sweep(sweep, root, executor, progress=False)
    assert executor.started == [pretrained.run_id, scratch.run_id]


def test_an_executor_with_its_own_queue_gets_every_ready_run_at_once(tmp_path: Path) -> None:
    sweep = load_sweep(fake_yaml(tmp_path, seeds="[0, 1, 2]"))
    executor = OneSlot(slots=None)
    run_sweep(sweep, tmp_path / "runs", executor, progress=False)
    assert executor.most_at_once == 6  # three pretrainings and three scratch runs
    assert len(executor.started) == 9


def test_a_zoo_entry_is_a_valid_init_from(tmp_path: Path) -> None:
    yaml_path = tmp_path / "zoo.yaml"
    yaml_path.write_text(
        "experiment: z\nprogram: fake_train\nargs: {backbone: gru, envs: env4}\n"
        "grid: {seed: [0]}\nstages:\n  - name: finetune\n    init_from: zoo:gru-env4\n"
    )
    sweep = load_sweep(yaml_path)
    executor = OneSlot()
    records = run_sweep(sweep, tmp_path / "runs", executor, progress=False)
    assert [r.status for r in records] == ["done"]  # started, not refused as a missing file
    assert "zoo:gru-env4" in executor.in_flight_args


def test_the_pretraining_more_runs_wait_for_starts_first(tmp_path: Path) -> None:
    yaml_path = tmp_path / "c.yaml"
    yaml_path.write_text(
        "experiment: c\nprogram: fake_train\nargs: {backbone: gru, total_steps: 300}\n"
        "grid: {seed: [0]}\nstages:\n"
        "  - name: pretrain\n    variants:\n"
        "      - {name: train-2, args: {envs: ['1-1']}}\n"
        "      - {name: train-3, args: {envs: [env4]}}\n"
        "  - name: finetune\n    args: {envs: [env1]}\n    variants:\n"
        "      - {name: scratch}\n"
        "      - {name: from-3, init_from: {stage: pretrain, match: [seed], where: {condition: train-3}}}\n"
        "  - name: polish\n    args: {envs: [env1]}\n    variants:\n"
        "      - {name: from-2, init_from: {stage: pretrain, match: [seed], where: {condition: train-2}}}\n"
        "      - {name: from-3-again, init_from: {stage: finetune, match: [seed], where: {condition: from-3}}}\n"
    )
    executor = OneSlot()
    run_sweep(load_sweep(yaml_path), tmp_path / "runs", executor, progress=False)
    # train-3 has two runs below it (from-3 and, through it, from-3-again), train-2 and from-3
    # one each; then the later stage in sweep order; the scratch run, which nothing waits for and
    # which starts from nothing, goes last.
    assert [short(r) for r in executor.started] == [
        "pretrain/gru-train-3-s0",
        "finetune/gru-from-3-s0",
        "pretrain/gru-train-2-s0",
        "polish/gru-from-2-s0",
        "polish/gru-from-3-again-s0",
        "finetune/gru-scratch-s0",
    ]


def test_a_dependent_left_out_of_the_selection_does_not_count(tmp_path: Path) -> None:
    yaml_path = tmp_path / "s.yaml"
    yaml_path.write_text(
        "experiment: s\nprogram: fake_train\nargs: {backbone: gru, total_steps: 300}\n"
        "grid: {seed: [0]}\nstages:\n"
        "  - name: pretrain\n    variants:\n"
        "      - {name: train-2, args: {envs: ['1-1']}}\n"
        "      - {name: train-3, args: {envs: [env4]}}\n"
        "  - name: finetune\n    args: {envs: [env1]}\n    variants:\n"
        "      - {name: from-2, init_from: {stage: pretrain, match: [seed], where: {condition: train-2}}}\n"
        "      - {name: from-3, init_from: {stage: pretrain, match: [seed], where: {condition: train-3}}}\n"
    )
    sweep = load_sweep(yaml_path)
    only = {s.run_id for s in sweep.runs if "from-2" not in s.name}
    executor = OneSlot()
    run_sweep(sweep, tmp_path / "runs", executor, progress=False, only=only)
    # train-2's fine-tune is not selected, so train-3, which a selected run waits for, goes first.
    assert [short(r) for r in executor.started] == [
        "pretrain/gru-train-3-s0",
        "finetune/gru-from-3-s0",
        "pretrain/gru-train-2-s0",
    ]
