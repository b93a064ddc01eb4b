"""The run directory's writers: metrics.csv, its TensorBoard and W&B mirrors."""

from __future__ import annotations

import csv
import importlib.util
import sys
import time
import types
from pathlib import Path
from typing import Any

import pytest

from morph import run_dir
from morph.run_dir import (
    TENSORBOARD_DIR,
    WANDB_ID_FILE,
    MetricsWriter,
    TensorBoardWriter,
    check_mirrors,
    open_mirrors,
)


class ListSink:
    """A mirror that keeps what it was given."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, str, str, float]] = []
        self.closed = False

    def write(self, step: int, wall_time: float, rows: Any) -> None:
        self.rows += [(step, m, k, v) for m, k, v in rows]

    def close(self) -> None:
        self.closed = True


def test_every_row_reaches_the_mirrors_also_from_a_generator(tmp_path: Path) -> None:
    sink = ListSink()
    writer = MetricsWriter(tmp_path / "metrics.csv", [sink])
    writer.write(10, 1.5, (r for r in [("env4", "success_rate", 0.5), ("all", "alpha", 0.1)]))
    writer.close()
    with (tmp_path / "metrics.csv").open(newline="") as f:
        assert len(list(csv.DictReader(f))) == 2
    assert sink.rows == [(10, "env4", "success_rate", 0.5), (10, "all", "alpha", 0.1)]
    assert sink.closed


def _next_second() -> None:
    """Wait for the next whole second. Event files are named by the second they were opened in
    and then by a per-process counter compared as text ("...9" sorts after "...10"), so two writers
    opened by one process within one second may be read back in the wrong order; a resumed run is
    another process, started later."""
    time.sleep(1.0 - time.time() % 1.0 + 0.01)


def test_tensorboard_tags_and_a_resume_hides_what_came_after_the_checkpoint(
    tmp_path: Path, tensorboard_scalars
) -> None:
    """A killed session wrote steps 0..5; the checkpoint was at 3; the resumed session rewrites
    4 and 5: TensorBoard shows each step once, with the resumed values, as metrics.csv keeps
    rows up to the checkpoint's step and the resumed rows after it."""
    log_dir = tmp_path / TENSORBOARD_DIR
    killed = TensorBoardWriter(log_dir, purge_step=0)
    for step in range(6):
        killed.write(step, 0.0, [("env4", "success_rate", step), ("all", "critic_loss", -step)])
    killed.close()
    _next_second()
    resumed = TensorBoardWriter(log_dir, purge_step=3 + 1)
    for step in (4, 5):
        resumed.write(step, 0.0, [("env4", "success_rate", 10 * step)])
    resumed.close()
    scalars = tensorboard_scalars(log_dir)
    assert scalars["env4/success_rate"] == [(0, 0), (1, 1), (2, 2), (3, 3), (4, 40), (5, 50)]
    assert scalars["all/critic_loss"] == [(0, 0), (1, -1), (2, -2), (3, -3)]
    # a new run in the same directory hides everything before it
    _next_second()
    TensorBoardWriter(log_dir, purge_step=0).write(7, 0.0, [("env4", "success_rate", 1.0)])
    assert tensorboard_scalars(log_dir)["env4/success_rate"] == [(7, 1.0)]


def test_open_mirrors_follows_the_flags(tmp_path: Path) -> None:
    pytest.importorskip("tensorboard")
    assert open_mirrors(tmp_path, tensorboard=False, wandb=False, resume_step=None, config={}) == []
    (mirror,) = open_mirrors(tmp_path, tensorboard=True, wandb=False, resume_step=None, config={})
    assert isinstance(mirror, TensorBoardWriter)
    mirror.close()
    assert (tmp_path / TENSORBOARD_DIR).is_dir()


def test_a_missing_package_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *args: None if name in ("wandb", "tensorboard") else real(name),
    )
    with pytest.raises(ValueError, match=r"^--wandb needs the wandb package.*pip install wandb"):
        check_mirrors(tensorboard=False, wandb=True)
    with pytest.raises(ValueError, match="--no-tensorboard") as err:
        check_mirrors(tensorboard=True, wandb=False)
    assert "\n" not in str(err.value)
    check_mirrors(tensorboard=False, wandb=False)


class FakeWandbRun:
    def __init__(self, calls: list[tuple[str, Any]]) -> None:
        self.calls = calls

    def log(self, data: dict[str, float], step: int) -> None:
        self.calls.append(("log", (step, data)))

    def finish(self) -> None:
        self.calls.append(("finish", None))


@pytest.fixture
def fake_wandb(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, Any]]:
    """A stand-in ``wandb`` module that records ``init``, ``log`` and ``finish``."""
    calls: list[tuple[str, Any]] = []
    ids = iter(["id-one", "id-two"])
    module = types.ModuleType("wandb")

    def init(**kwargs: Any) -> FakeWandbRun:
        calls.append(("init", kwargs))
        return FakeWandbRun(calls)

    module.init = init  # type: ignore[attr-defined]
    module.util = types.SimpleNamespace(generate_id=lambda: next(ids))  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "wandb", module)
    monkeypatch.delenv("WANDB_PROJECT", raising=False)
    return calls


def test_wandb_logs_each_step_and_a_resume_continues_the_same_run(
    tmp_path: Path, fake_wandb: list[tuple[str, Any]]
) -> None:
    first = run_dir.WandbWriter(tmp_path, {"seed": 3}, resume=False)
    first.write(100, 2.0, [("env4", "success_rate", 0.25), ("all", "alpha", 0.5)])
    first.close()
    assert (tmp_path / WANDB_ID_FILE).read_text().strip() == "id-one"
    run_dir.WandbWriter(tmp_path, {"seed": 3}, resume=True).close()
    run_dir.WandbWriter(tmp_path, {"seed": 3}, resume=False).close()  # a new run: a new id
    inits = [kw for name, kw in fake_wandb if name == "init"]
    assert [kw["id"] for kw in inits] == ["id-one", "id-one", "id-two"]
    assert inits[0]["project"] == "morph" and inits[0]["config"] == {"seed": 3}
    assert inits[0]["resume"] == "allow" and inits[0]["name"] == tmp_path.name
    assert ("log", (100, {"env4/success_rate": 0.25, "all/alpha": 0.5})) in fake_wandb
