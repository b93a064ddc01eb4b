"""Seed groups: runs are pooled as seeds only when everything in config.json but the seed matches."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from analysis import stats
from analysis.load import group_key, load_runs, model_label, only_arms, training_overrides
from analysis.report import main


def _evals_run(make_run, root: Path, seed: int, value: float, **kwargs) -> Path:
    return make_run(
        root,
        experiment="d",
        stage="train",
        condition="dr",
        backbone="gru",
        seed=seed,
        evals={"env1": value},
        **kwargs,
    )


def test_runs_that_differ_in_more_than_the_seed_are_not_pooled(tmp_path: Path, make_run) -> None:
    _evals_run(make_run, tmp_path, 0, 0.2, total_steps=1000, suffix="-a")
    _evals_run(make_run, tmp_path, 1, 0.4, total_steps=1000, suffix="-b")
    _evals_run(make_run, tmp_path, 0, 0.9, total_steps=2000, suffix="-c")  # seed 0 again, longer
    table = load_runs(tmp_path)
    assert table.runs["group"].nunique() == 2
    final = stats.final_success(table).set_index("variant")
    assert final.loc["total_steps=1000", "n"] == 2
    assert final.loc["total_steps=1000", "mean_pct"] == pytest.approx(30.0)
    assert final.loc["total_steps=2000", "n"] == 1
    assert final.loc["total_steps=2000", "mean_pct"] == pytest.approx(90.0)
    assert any("2 groups of runs differ in more than the seed" in n for n in table.notes)


def test_overrides_and_tags_enter_the_group_but_the_seed_tag_does_not(
    tmp_path: Path, make_run
) -> None:
    _evals_run(make_run, tmp_path, 0, 0.2)
    _evals_run(make_run, tmp_path, 1, 0.4)  # tags differ only in "seed": same group
    _evals_run(
        make_run, tmp_path, 2, 0.6, suffix="-lr", config={"sac_overrides": ["sac.actor_lr=0.001"]}
    )
    table = load_runs(tmp_path)
    by_seed = table.runs.set_index("seed")
    assert by_seed.loc[0, "group"] == by_seed.loc[1, "group"] != by_seed.loc[2, "group"]
    # a SAC override makes another model (its label), not a variant of one
    base = by_seed.loc[0, "backbone"]
    assert by_seed.loc[1, "backbone"] == base
    assert by_seed.loc[2, "backbone"].endswith("(sac.actor_lr=0.001)")
    assert set(by_seed["variant"]) == {""}
    out = tmp_path / "report"
    assert main([str(tmp_path), "--out", str(out), "--reps", "5"]) == 0
    seed_groups = pd.read_csv(out / "seed_groups.csv").set_index("backbone")
    assert seed_groups.loc[base, "seeds"] == "0, 1"
    assert seed_groups.loc[by_seed.loc[2, "backbone"], "n"] == 1


def test_fine_tunes_from_their_own_seeds_pretrained_agent_are_one_group(
    tmp_path: Path, make_run
) -> None:
    def pretrain(seed: int, total_steps: int) -> str:
        run = make_run(
            tmp_path,
            experiment="a",
            stage="pretrain",
            condition="train-4",
            backbone="gru",
            seed=seed,
            total_steps=total_steps,
        )
        return str((run / "checkpoint.pt").resolve())

    # seeds 0 and 1 pretrained alike; seed 2 pretrained for longer (another group)
    ckpts = {0: pretrain(0, 1000), 1: pretrain(1, 1000), 2: pretrain(2, 5000)}
    for seed, ckpt in ckpts.items():
        make_run(
            tmp_path,
            experiment="a",
            stage="finetune",
            condition="pretrained-4",
            backbone="gru",
            seed=seed,
            init_from=ckpt,
            evals={"env4": 0.5},
        )
    runs = load_runs(tmp_path).runs
    ft = runs[runs["stage"] == "finetune"].set_index("seed")
    assert ft.loc[0, "group"] == ft.loc[1, "group"] != ft.loc[2, "group"]
    assert ft.loc[0, "variant"].startswith("init_from.group=")
    assert ft.loc[0, "variant"] != ft.loc[2, "variant"]


def test_a_seed_twice_in_one_group_is_flagged_and_counted_once(tmp_path: Path, make_run) -> None:
    _evals_run(make_run, tmp_path, 0, 0.2, suffix="-aaaa")
    _evals_run(make_run, tmp_path, 0, 0.8, suffix="-bbbb")  # the same configuration and seed
    _evals_run(make_run, tmp_path, 1, 0.4, suffix="-cccc")
    table = load_runs(tmp_path)
    assert sorted(table.runs["run"]) == ["d/train/gru-dr-s0-aaaa", "d/train/gru-dr-s1-cccc"]
    assert table.duplicates == {"d/train/gru-dr-s0-aaaa": ("d/train/gru-dr-s0-bbbb",)}
    final = stats.final_success(table).iloc[0]
    assert final["n"] == 2 and final["mean_pct"] == pytest.approx(30.0)
    out = tmp_path / "report"
    assert main([str(tmp_path), "--out", str(out), "--reps", "5"]) == 0
    report = (out / "report.md").read_text()
    assert "seed 0 appears in 2 runs" in report
    assert (
        "kept d/train/gru-dr-s0-aaaa (the first by path), left out d/train/gru-dr-s0-bbbb" in report
    )


def test_what_only_changes_the_records_does_not_split_a_group(tmp_path: Path, make_run) -> None:
    _evals_run(make_run, tmp_path, 0, 0.2, config={"tensorboard": True, "checkpoint_every": 500})
    _evals_run(make_run, tmp_path, 1, 0.4, config={"tensorboard": False, "log_every": 50})
    assert load_runs(tmp_path).runs["group"].nunique() == 1


def test_the_plateau_rule_enters_a_group_only_where_a_run_used_it() -> None:
    old = {"backbone": "gru", "seed": 0}  # written before the rule existed
    off = {"backbone": "gru", "seed": 1, "stop_at_success": 0.0, "stop_patience": 3}
    off_other_patience = {**off, "stop_patience": 5}  # no rule: the patience changes nothing
    on = {**off, "stop_at_success": 0.95}
    assert group_key(old) == group_key(off) == group_key(off_other_patience)
    assert "stop_at_success" not in group_key(off)  # (so old runs keep their group ids)
    assert group_key(on) != group_key(off)
    assert group_key(on) != group_key({**on, "stop_patience": 5})


def test_a_derived_override_groups_with_the_same_override_given() -> None:
    old = {"backbone": "gru", "seed": 0, "sac_overrides": ["compile=true"]}  # before 'derived'
    new = {"backbone": "gru", "seed": 1, "sac_overrides": [], "derived": {"sac.compile": "true"}}
    chosen = {"backbone": "gru", "seed": 2, "sac_overrides": ["compile=true"], "derived": {}}
    assert group_key(old) == group_key(new) == group_key(chosen)
    other = {"backbone": "gru", "seed": 3, "sac_overrides": ["compile=true", "tau=0.01"]}
    assert group_key(other) != group_key(new)  # a derived field is one override among others


def test_the_compile_and_the_fused_step_do_not_split_a_group() -> None:
    """They compute the same update to rounding, so eager, compiled and fused runs pool."""
    eager = {"backbone": "gru", "seed": 0, "sac_overrides": ["compile=false"]}
    derived = {"sac.compile": "true", "sac.fused": "true"}
    fused = {"backbone": "gru", "seed": 1, "sac_overrides": [], "derived": derived}
    old = {"backbone": "gru", "seed": 2}  # before either existed
    assert group_key(eager) == group_key(fused) == group_key(old)
    assert group_key({**eager, "sac_overrides": ["compile=false", "fused=true"]}) == group_key(
        eager
    )
    assert group_key({**eager, "sac_overrides": ["gamma=0.9"]}) != group_key(eager)


def test_a_run_from_before_recipes_groups_with_the_sac_recipe() -> None:
    legacy = {"backbone": "gru", "seed": 0}
    plain = {"backbone": "gru", "seed": 1, "recipe": "sac"}
    morph = {"backbone": "gru", "seed": 2, "recipe": "morph"}
    assert group_key(legacy) == group_key(plain) != group_key(morph)


def test_two_versions_of_one_preset_are_not_pooled_but_a_field_added_later_is_its_default(
    tmp_path: Path, make_run
) -> None:
    import dataclasses

    from morph.backbones import get_backbone

    gated = dataclasses.asdict(get_backbone("gnn").presets["default"])
    smp = dataclasses.asdict(get_backbone("gnn").presets["smp"])
    before_option = {k: v for k, v in gated.items() if k != "shared_rounds"}
    assert gated["shared_rounds"] is True  # (the field's default: the behaviour before it)
    run = {"backbone": "gnn", "preset": "default"}
    assert group_key({**run, "seed": 0, "backbone_config": gated}) == group_key(
        {**run, "seed": 1, "backbone_config": before_option}
    )
    assert group_key({**run, "seed": 0, "backbone_config": gated}) != group_key(
        {**run, "seed": 1, "backbone_config": smp}
    )
    # the gated layer's sparse and dense forms are one network (GNNConfig.execution_fields)
    dense, sparse = {**gated, "graph": "dense"}, {**gated, "graph": "sparse"}
    assert group_key({**run, "seed": 0, "backbone_config": dense}) == group_key(
        {**run, "seed": 1, "backbone_config": sparse}
    )
    given_sparse = {**run, "seed": 1, "backbone_overrides": ["graph=sparse"]}
    assert group_key({**given_sparse, "backbone_config": sparse}) == group_key(
        {**run, "seed": 0, "backbone_config": dense}
    )
    assert group_key(given_sparse) == group_key({**run, "seed": 0})  # (no backbone_config)
    wider = {**run, "seed": 1, "backbone_overrides": ["hidden=64"]}
    assert group_key(wider) != group_key({**run, "seed": 0})
    newer = {**gated, "graph": "sparse", "a_field_from_a_newer_version": 1}
    assert group_key({**run, "seed": 1, "backbone_config": newer})["backbone_config"] == {
        k: v for k, v in newer.items() if k != "graph"
    }
    smp_dense = {**smp, "graph": "dense"}  # (the smp layer's dense form has other parameters)
    assert group_key({**run, "seed": 0, "backbone_config": smp_dense}) != group_key(
        {**run, "seed": 1, "backbone_config": {**smp, "graph": "sparse"}}
    )
    # in a cell the two versions are two groups, told apart by what differs in their networks
    for seed, network in enumerate((gated, smp)):
        make_run(
            tmp_path,
            experiment="f",
            stage="scratch",
            condition="scratch",
            backbone="gnn",
            seed=seed,
            evals={"env4": 0.5},
            config={"preset": "default", "backbone_config": network},
        )
    runs = load_runs(tmp_path).runs
    assert runs["group"].nunique() == 2
    assert all("backbone_config.conv=" in v for v in runs["variant"])


def test_parameter_counts_are_read_and_shown_per_group(tmp_path: Path, make_run) -> None:
    from analysis.tables import seed_groups

    counts = {"actor": 106370, "critic": 79521, "actor_trainable": 106370}
    _evals_run(make_run, tmp_path, 0, 0.2, config={"param_counts": counts})
    _evals_run(make_run, tmp_path, 1, 0.4, config={"param_counts": counts})
    runs = load_runs(tmp_path).runs
    assert list(runs["parameters"]) == ["106,370 / 79,521"] * 2
    assert list(seed_groups(runs)["parameters"]) == ["106,370 / 79,521"]
    (only,) = seed_groups(load_runs(tmp_path / "d" / "train").runs.drop(columns="parameters"))[
        "parameters"
    ]
    assert only == ""  # (a runs table without the column)


def test_the_steps_a_run_trained_and_what_stopped_it_are_read_from_done_json(
    tmp_path: Path, make_run
) -> None:
    from morph.atomic import atomic_write_json

    plateaued = _evals_run(make_run, tmp_path, 0, 0.9, suffix="-a")
    atomic_write_json(plateaued / "done.json", {"step": 600, "stopped_by": "plateau"})
    _evals_run(make_run, tmp_path, 1, 0.9, suffix="-b")  # a done.json without those keys
    unreadable = _evals_run(make_run, tmp_path, 2, 0.9, suffix="-c")
    (unreadable / "done.json").write_text("{not json")
    runs = load_runs(tmp_path).runs.sort_values("seed")
    assert runs["steps_done"].tolist()[0] == 600 and runs["stopped_by"].tolist()[0] == "plateau"
    assert runs["steps_done"].isna().tolist()[1:] == [True, True]
    assert runs["stopped_by"].isna().tolist()[1:] == [True, True]
    assert runs["total_steps"].tolist() == [1000, 1000, 1000]  # the budget stays the budget


def test_model_label_names_preset_and_recipe() -> None:
    assert model_label("gru", None) == model_label("gru", "default", "sac") == "gru"
    assert model_label("gru", "paper", "paper") == "gru[paper]"
    assert model_label("gnn", "default", "morph") == "gnn+morph"
    assert model_label("mlp", "tiny", "morph") == "mlp[tiny]+morph"
    assert model_label("gru", "default", "morph2", "reach") == "gru+morph2+reach"
    assert model_label("gru", "default", "morph2", "metres") == "gru+morph2"


def test_model_label_names_the_network_overrides_sorted() -> None:
    assert model_label("gnn", "default", "morph2", None, ["shared_rounds=false", "hidden=60"]) == (
        "gnn(hidden=60 shared_rounds=false)+morph2"
    )
    assert model_label("gru", "paper", None, "reach", ["gru_hidden=16"]) == (
        "gru[paper](gru_hidden=16)+reach"
    )
    assert model_label("gru", "default", "morph2", None, []) == "gru+morph2"
    # rliable keys backbone pairs as "x,y": a comma inside a value must not reach the label
    assert model_label("mlp", None, None, None, ["widths=[64,64]"]) == "mlp(widths=[64;64])"


def test_model_label_names_the_sac_overrides_after_the_recipe() -> None:
    assert model_label("transformer", "default", "morph2", None, [], ["init_alpha=0.03"]) == (
        "transformer+morph2(init_alpha=0.03)"
    )
    # a plain-SAC run with overrides is no longer plain SAC: its label names the recipe
    assert model_label("gru", None, None, None, [], ["tau=0.02", "gamma=0.98"]) == (
        "gru+sac(gamma=0.98 tau=0.02)"
    )
    assert model_label("gnn", "default", "morph2", "reach", ["hidden=60"], ["init_alpha=0.1"]) == (
        "gnn(hidden=60)+morph2(init_alpha=0.1)+reach"
    )


def test_training_overrides_keep_what_changes_the_update() -> None:
    config = {
        "sac_overrides": ["token_units=reach", "init_alpha=0.03", "fused=false"],
        "derived": {"sac.fused": True, "sac.compile": True, "backbone.graph": "dense"},
    }
    # fused and compile change how the update computes, token_units is the label's +reach
    assert training_overrides(config) == ["init_alpha=0.03"]
    assert training_overrides({}) == []


def test_runs_with_sac_overrides_are_their_own_model(tmp_path: Path, make_run) -> None:
    """Two groups of one backbone and recipe that differ in a SAC setting are two models, not
    two tasks of one: the comparison sets them side by side on the one task they share. The
    fields that change only how the update computes (``fused``, derived by the automatic
    compile) do not enter the label."""
    for seed, sac_overrides, derived in (
        (0, [], {"sac.fused": True}),
        (1, [], {}),
        (0, ["init_alpha=0.03"], {"sac.fused": True}),
        (1, ["init_alpha=0.03"], {}),
    ):
        make_run(
            tmp_path,
            experiment="f",
            stage="scratch",
            condition="scratch",
            backbone="transformer",
            seed=seed,
            evals={"env4": 0.5 + 0.1 * seed},
            suffix=f"-{len(sac_overrides)}",
            config={"recipe": "morph2", "sac_overrides": sac_overrides, "derived": derived},
        )
    runs = load_runs(tmp_path).runs.sort_values(["backbone", "seed"])
    assert runs["backbone"].tolist() == [
        "transformer+morph2",
        "transformer+morph2",
        "transformer+morph2(init_alpha=0.03)",
        "transformer+morph2(init_alpha=0.03)",
    ]
    assert set(runs["variant"]) == {""}
    out = tmp_path / "report"
    assert main([str(tmp_path), "--out", str(out), "--reps", "5"]) == 0
    aggregates = pd.read_csv(out / "backbones_aggregates.csv")
    assert set(aggregates["n_tasks"]) == {1}
    assert set(aggregates["n_runs"]) == {2}


def test_runs_with_network_overrides_are_their_own_model(tmp_path: Path, make_run) -> None:
    """A run that resized its preset (the parameter-matched rows) is labelled apart, so the
    backbone comparison sets it beside the preset's runs; an override that changes only how the
    network computes (the gated gnn's ``graph``) does not split the label."""
    gated = {"conv": "gated", "hidden": 48, "rounds": 3, "head_layers": 1}
    for seed, overrides, network in (
        (0, [], gated),
        (1, ["graph=sparse"], {**gated, "graph": "sparse"}),
        (0, ["shared_rounds=false", "hidden=60"], {**gated, "hidden": 60, "shared_rounds": False}),
    ):
        make_run(
            tmp_path,
            experiment="f",
            stage="scratch",
            condition="scratch",
            backbone="gnn",
            seed=seed,
            evals={"env4": 0.5},
            suffix=f"-{len(overrides)}",
            config={"backbone_overrides": overrides, "backbone_config": network},
        )
    labels = load_runs(tmp_path).runs.sort_values(["backbone", "seed"])["backbone"].tolist()
    assert labels == ["gnn", "gnn", "gnn(hidden=60 shared_rounds=false)"]
    out = tmp_path / "report"
    assert main([str(tmp_path), "--out", str(out), "--reps", "5"]) == 0
    pairs = pd.read_csv(out / "backbones_improvement_probability.csv")
    assert {"gnn", "gnn(hidden=60 shared_rounds=false)"} <= set(pairs.iloc[:, 0]) | set(
        pairs.iloc[:, 1]
    )


def test_where_accepts_any_value_given_for_a_key_and_every_key(tmp_path: Path, make_run) -> None:
    """``--where`` as ``morph.sweep`` reads it: a key given twice accepts either value; different
    keys must all match."""
    for experiment, backbone in (("a", "gru"), ("a", "mlp"), ("f", "gru"), ("d", "gru")):
        make_run(
            tmp_path,
            experiment=experiment,
            stage="train",
            condition="c",
            backbone=backbone,
            seed=0,
            evals={"env1": 0.5},
        )
    both = load_runs(tmp_path, where={"experiment": ("a", "f"), "backbone": "gru"}).runs
    assert sorted(both["experiment"]) == ["a", "f"]
    assert set(both["backbone"]) == {"gru"}
    assert len(load_runs(tmp_path, where={"experiment": "a"}).runs) == 2
    out = tmp_path / "report"
    argv = [str(tmp_path), "--out", str(out), "--reps", "5"]
    assert main([*argv, "--where", "experiment=a", "--where", "experiment=d"]) == 0
    assert set(pd.read_csv(out / "runs.csv")["experiment"]) == {"a", "d"}


def test_only_arms_keeps_every_label_runs_gave_one_arm(tmp_path: Path, make_run) -> None:
    """One run wrote ``1.0-1.0`` (the label), another ``1-1`` (as typed): both are the arm."""
    for seed, label in enumerate(("1.0-1.0", "1-1")):
        make_run(tmp_path, experiment="h", stage="train", condition="c", backbone="gru",
                 seed=seed, evals={label: 0.5, "env4": 0.9})  # fmt: skip
    table = only_arms(load_runs(tmp_path), ["1-1"])
    assert set(table.evals["morphology"]) == {"1.0-1.0", "1-1"}
    assert len(table.runs) == 2
    assert not (table.metrics["morphology"] == "env4").any()
