"""Tests of morph.config: the run config, its derived layout and --set overrides."""

from __future__ import annotations

import dataclasses

import pytest

from morph.backbones import get_backbone
from morph.config import RunLayout, TrainConfig, apply_overrides, split_specs
from morph.morphology import PAPER_ENVS, MorphologySampler, parse_spec
from morph.recipes import get_recipe
from morph.sac import SACConfig


def test_default_is_the_papers_headline_experiment() -> None:
    layout = RunLayout.from_config(TrainConfig())
    assert [m.n_links for m in layout.train] == [2, 4]
    assert PAPER_ENVS["env4"] in layout.eval
    assert layout.n_max == 4 and layout.num_groups == 2
    assert layout.num_envs == 2 * get_recipe(TrainConfig().recipe).arms_per_morphology


def test_json_round_trip() -> None:
    config = TrainConfig(
        envs=("env2", "1-1+U"), tags=(("a", "1"), ("b", "x")), sac_overrides=("gamma=0.9",)
    )
    assert TrainConfig.from_json(config.to_json()) == config
    with pytest.raises(ValueError, match="unknown TrainConfig keys"):
        TrainConfig.from_json({**config.to_json(), "bogus": 1})


def test_layout_with_sampler_groups_by_link_count() -> None:
    layout = RunLayout.from_config(TrainConfig(envs=("random:n=2-5",), eval_envs=("env1",)))
    assert isinstance(layout.train, MorphologySampler)
    assert layout.n_max == 5 and layout.num_groups == 5
    assert layout.group_of(parse_spec("1-1-1")) == 2


def test_n_max_smaller_than_training_arms_is_an_error() -> None:
    with pytest.raises(ValueError, match="smaller than"):
        RunLayout.from_config(TrainConfig(envs=("env1",), n_max=3))


def test_eval_envs_cannot_be_a_sampler() -> None:
    with pytest.raises(ValueError, match="eval_envs"):
        RunLayout.from_config(TrainConfig(eval_envs=("random",)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"total_steps": 0}, "total_steps"),
        ({"finetune": "partial"}, "finetune"),
        ({"device": "tpu"}, "device"),
        ({"log_every": 0}, "log_every"),
        ({"n_max": 17}, "n_max"),
    ],
)
def test_validation(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TrainConfig(**kwargs)


def test_overrides_are_typed() -> None:
    sac = apply_overrides(
        SACConfig(), ["gamma=0.98", "batch_size=128", "alpha_mode=fixed", "max_grad_norm=10"], "sac"
    )
    assert (sac.gamma, sac.batch_size, sac.alpha_mode, sac.max_grad_norm) == (
        0.98,
        128,
        "fixed",
        10.0,
    )
    assert apply_overrides(SACConfig(), ["max_grad_norm=null"], "sac").max_grad_norm is None
    gru = apply_overrides(
        get_backbone("gru").presets["default"], ["gru_hidden=16", "bidirectional=true"], "backbone"
    )
    assert gru.gru_hidden == 16 and gru.bidirectional is True


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("gama=0.9", "unknown sac field 'gama'"),
        ("gamma", "FIELD=VALUE"),
        ("batch_size=2.5", "expected int"),
        ("alpha_mode=magic", "expected one of"),
        ("gamma=[1", "not valid YAML"),
        ("gamma=1.5", "gamma must be in"),
    ],
)
def test_bad_overrides(item: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        apply_overrides(SACConfig(), [item], "sac")


def test_split_specs() -> None:
    assert split_specs("env1, env2,") == ("env1", "env2")
    assert split_specs("random:n=2-4:len=0.5-1") == ("random:n=2-4:len=0.5-1",)
    with pytest.raises(ValueError, match="stand alone"):
        split_specs("random,env1")


def test_backbone_config_is_the_preset_with_the_overrides() -> None:
    config = TrainConfig(backbone="gnn", preset="smp", backbone_overrides=("hidden=16",))
    expected = dataclasses.replace(get_backbone("gnn").presets["smp"], hidden=16)
    assert config.backbone_config() == expected
    paper = TrainConfig(backbone="gru", recipe="paper")  # the recipe's own networks
    assert paper.backbone_config() == get_backbone("gru").presets["paper"]
    with pytest.raises(ValueError, match="has no preset 'nosuch'; presets: default"):
        TrainConfig(backbone="gnn", preset="nosuch").backbone_config()
    with pytest.raises(ValueError, match="unknown backbone field 'width'"):
        TrainConfig(backbone="gnn", backbone_overrides=("width=3",)).backbone_config()
