"""Tests of morph.recipes: what each recipe sets, and that the user's own choices beat it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from reliability.tiny import TINY  # tests/reliability/tiny.py

from morph.config import RunLayout, TrainConfig, apply_overrides
from morph.recipes import DEFAULT_RECIPE, LEGACY_RECIPE, RECIPES, get_recipe
from morph.sac import SACConfig
from morph.train.cli import build_parser, config_from_args


def sac_of(config: TrainConfig) -> SACConfig:
    """The SAC config a run of ``config`` trains with."""
    return apply_overrides(SACConfig(), config.overrides("sac"), "sac")


def test_the_default_recipe_is_morph2() -> None:
    assert TrainConfig().recipe == DEFAULT_RECIPE == "morph2"
    sac = sac_of(TrainConfig())
    assert (sac.her_future_k, sac.updates_per_step) == (4, 0.5)
    assert (sac.actor_lr, sac.critic_lr, sac.gamma) == (1e-3, 1e-3, 0.98)
    layout = RunLayout.from_config(TrainConfig(envs=("1-1", "env1", "env4")))
    assert layout.num_envs == 3 * 4


def test_morph2_is_morph_with_faster_learning_rates_and_a_shorter_horizon() -> None:
    morph, morph2 = sac_of(TrainConfig(recipe="morph")), sac_of(TrainConfig(recipe="morph2"))
    assert (morph2.actor_lr, morph2.critic_lr, morph2.gamma) == (1e-3, 1e-3, 0.98)
    assert morph2.alpha_lr == morph.alpha_lr == SACConfig().alpha_lr
    rest = {"actor_lr": 3e-4, "critic_lr": 3e-4, "gamma": 0.99}
    assert dataclasses.replace(morph2, **rest) == morph
    assert RunLayout.from_config(TrainConfig(recipe="morph2")).num_envs == 2 * 4


def test_sac_recipe_is_plain_sac_and_two_arms_per_morphology() -> None:
    config = TrainConfig(recipe="sac")
    assert config.overrides("sac") == ()
    assert sac_of(config) == SACConfig()
    assert RunLayout.from_config(config).num_envs == 2 * 2
    sampler = TrainConfig(recipe="sac", envs=("random:n=2-5",), eval_envs=("env1",))
    assert RunLayout.from_config(sampler).num_envs == 8


def test_the_users_values_beat_the_recipes() -> None:
    config = TrainConfig(sac_overrides=("her_future_k=0", "batch_size=64"), num_envs=3)
    sac = sac_of(config)
    assert (sac.her_future_k, sac.updates_per_step, sac.batch_size) == (0, 0.5, 64)
    assert RunLayout.from_config(config).num_envs == 3


def test_the_command_line_layers_recipe_then_user() -> None:
    parse = build_parser().parse_args
    config = config_from_args(parse(["--recipe", "sac", "--updates-per-step", "0.25"]))
    assert config.recipe == "sac" and sac_of(config).updates_per_step == 0.25
    config = config_from_args(parse(["--set", "sac.her_future_k=2"]))
    assert config.recipe == "morph2" and sac_of(config).her_future_k == 2
    with pytest.raises(SystemExit):
        parse(["--recipe", "fast"])


def test_paper_recipe_is_the_papers_networks_with_plain_sac() -> None:
    config = TrainConfig(recipe="paper")
    assert config.preset == "paper" and sac_of(config) == SACConfig()
    assert TrainConfig(recipe="paper", preset="tiny").preset == "tiny"  # (smoke runs)
    with pytest.raises(ValueError, match="recipe 'paper' is defined for backbone gru only"):
        TrainConfig(recipe="paper", backbone="gnn")


def test_unknown_recipe_names_the_accepted_ones() -> None:
    with pytest.raises(
        ValueError, match="unknown recipe 'fast'; recipes: morph, morph2, sac, paper"
    ):
        TrainConfig(recipe="fast")
    assert list(RECIPES) == ["morph", "morph2", "sac", "paper"]
    with pytest.raises(ValueError, match="unknown recipe"):
        get_recipe("")


def test_a_config_from_before_recipes_reads_as_plain_sac() -> None:
    data = TrainConfig().to_json()
    del data["recipe"]
    config = TrainConfig.from_json(data)
    assert config.recipe == LEGACY_RECIPE == "sac" and sac_of(config) == SACConfig()
    assert TrainConfig.from_json(TrainConfig().to_json()).recipe == "morph2"


def test_recipe_values_are_valid_sac_fields() -> None:
    for name, recipe in RECIPES.items():
        apply_overrides(SACConfig(), recipe.overrides(), f"recipe {name}")  # raises if not
        assert recipe.arms_per_morphology >= 1


def test_a_tiny_run_trains_with_the_default_recipe(tmp_path: Path) -> None:
    from morph import train
    from morph.checkpoint import load_checkpoint
    from morph.run_dir import CHECKPOINT_FILE, CONFIG_FILE

    flags = [a for a in TINY if a not in ("--recipe", "sac")]  # the default recipe
    run = tmp_path / "run"
    argv = [*flags, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
            "--total-steps", "400", "--run-dir", str(run)]  # fmt: skip
    assert train.main(argv) == 0
    config = json.loads((run / CONFIG_FILE).read_text())
    assert config["recipe"] == "morph2" and config["sac"]["her_future_k"] == 4
    assert config["sac"]["gamma"] == 0.98
    state = load_checkpoint(run / CHECKPOINT_FILE)
    assert state["agent"]["num_updates"] == (400 - 64) // 2  # 0.5 updates per arm-step from 64
