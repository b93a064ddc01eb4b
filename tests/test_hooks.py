"""The training loop's hooks (``morph.hooks``): the sections it enters, the update callback, and
that hooks change nothing the run computes."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from morph.config import TrainConfig
from morph.hooks import (
    LOOP_SECTIONS,
    NULL_HOOKS,
    NULL_TIMER,
    UPDATE_LOOP_SECTIONS,
    TrainHooks,
)
from morph.sac import UpdateStats
from morph.train import Trainer


def _config(**sac: object) -> TrainConfig:
    over = {"learning_starts": 40, "batch_size": 16, **sac}
    return TrainConfig(
        recipe="sac",  # (one update per arm-step: the update counts below)
        backbone="mlp",
        preset="tiny",
        envs=("env1",),
        eval_envs=("env1",),
        total_steps=60,
        num_envs=2,
        eval_every=0,
        log_every=20,
        final_eval_episodes=1,
        checkpoint_every=0,
        tensorboard=False,
        sac_overrides=tuple(f"{k}={v}" for k, v in over.items()),
    )


class Recorder(TrainHooks):
    """Records every section entered and every update seen."""

    def __init__(self) -> None:
        self.events: list[str] = []
        self.update_steps: list[int] = []

    @contextlib.contextmanager
    def section(self, name: str) -> Iterator[None]:
        self.events.append(name)
        yield

    def on_update(self, trainer: Trainer, stats: UpdateStats) -> None:
        assert isinstance(stats, UpdateStats)
        self.events.append("on_update")
        self.update_steps.append(trainer.step)


def _actor(trainer: Trainer) -> list[torch.Tensor]:
    return [t.detach().clone() for t in trainer.agent.actor.state_dict().values()]


def test_the_default_hooks_do_nothing_and_share_one_context() -> None:
    assert NULL_HOOKS.section("env") is NULL_HOOKS.section("update") is NULL_TIMER.section("x")
    assert NULL_HOOKS.on_update(None, None) is None  # type: ignore[arg-type]


@pytest.mark.parametrize("sac", [{}, {"her_future_k": 1, "n_step": 2}], ids=["plain", "her"])
def test_sections_and_updates_are_reported_in_loop_order(tmp_path: Path, sac: dict) -> None:
    recorder = Recorder()
    trainer = Trainer(_config(**sac), tmp_path / "run", progress=False, hooks=recorder)
    trainer.run()
    per_step = list(LOOP_SECTIONS if sac else LOOP_SECTIONS[:-1])  # hindsight only with HER
    per_update = [*UPDATE_LOOP_SECTIONS, "on_update"]
    expected: list[str] = []
    for step in range(2, 61, 2):  # K = 2 arms: arm-steps 2, 4, ..., 60
        expected += per_step
        expected += per_update * (max(0, step - 39) - max(0, step - 41))  # updates owed
    assert recorder.events == expected
    assert len(recorder.update_steps) == trainer.agent.num_updates == 21
    assert recorder.update_steps[0] == 40 and recorder.update_steps[-1] == 60


def test_hooks_change_nothing_the_run_computes(tmp_path: Path) -> None:
    plain = Trainer(_config(), tmp_path / "plain", progress=False)
    plain.run()
    hooked = Trainer(_config(), tmp_path / "hooked", progress=False, hooks=Recorder())
    hooked.run()
    assert plain.agent.num_updates == hooked.agent.num_updates
    for a, b in zip(_actor(plain), _actor(hooked), strict=True):
        assert torch.equal(a, b)
