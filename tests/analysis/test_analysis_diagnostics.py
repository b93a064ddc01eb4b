"""Training diagnostics: per-step reduction over arms and groups, step bins, seeds' quartiles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import diagnostics
from analysis.load import load_runs


def _one(curves: pd.DataFrame, metric: str, **where: object) -> pd.DataFrame:
    out = curves[curves["metric"] == metric]
    for k, v in where.items():
        out = out[out[k] == v]
    return out


def test_each_step_is_the_mean_over_arms_and_temperature_groups(tmp_path: Path, make_run) -> None:
    make_run(
        tmp_path,
        experiment="d_domain_randomisation",
        stage="train",
        condition="dr",
        backbone="gru",
        seed=0,
        total_steps=400,
        rows=[
            (100, "env1", "success_rate", 0.2),
            (100, "env7", "success_rate", 0.6),
            (100, "group0", "alpha", 0.1),
            (100, "group1", "alpha", 0.3),
            (100, "all", "q_mean", -2.0),
            (400, "all", "q_mean", 5.0),
        ],
    )
    curves = diagnostics.run_curves(load_runs(tmp_path), bins=4)
    assert _one(curves, "success_rate", bin=100)["value"].tolist() == pytest.approx([40.0])
    assert _one(curves, "alpha", bin=100)["value"].tolist() == pytest.approx([0.2])
    q = _one(curves, "q_mean")  # bins of 100 steps; where no seed logged, no bin
    assert q["bin"].tolist() == [100, 400]
    assert q["value"].tolist() == pytest.approx([-2.0, 5.0])
    assert "critic_loss" not in set(curves["metric"])  # logged, but not a drawn diagnostic
    assert list(curves.columns) == list(diagnostics.COLUMNS)


def test_uneven_training_rows_fall_into_shared_bins(tmp_path: Path, make_run) -> None:
    # Seed 0 logs its episodes at 30, 60 and 100; seed 1 at 20 and 90: bins of 25 steps.
    for seed, rows in (
        (0, [(30, 1.0), (60, 0.0), (100, 1.0)]),
        (1, [(20, 0.0), (90, 0.5)]),
    ):
        make_run(
            tmp_path,
            experiment="f_learning_env4",
            stage="scratch",
            condition="scratch",
            backbone="gru",
            seed=seed,
            total_steps=100,
            rows=[(s, "env4", "train_success_rate", v) for s, v in rows],
        )
    curves = diagnostics.run_curves(load_runs(tmp_path), bins=4)
    train = _one(curves, "train_success_rate")
    assert train[train["seed"] == 0]["bin"].tolist() == [50, 75, 100]  # from its first bin on
    seed1 = train[train["seed"] == 1]
    assert seed1["bin"].tolist() == [25, 50, 75, 100]
    assert seed1["value"].tolist() == pytest.approx([0.0, 50 / 3, 100 / 3, 50.0])  # interpolated
    s = diagnostics.summary(curves)
    s = s[s["metric"] == "train_success_rate"].set_index("bin")
    assert s.loc[100, "n"] == 2
    assert s.loc[100, "median"] == pytest.approx(75.0)  # seeds at 100 % and 50 %
    assert s.loc[100, "q25"] == pytest.approx(62.5)
    assert s.loc[50, "n"] == 2  # every seed has a value where both ran
    assert s.loc[25, "n"] == 1
    assert np.isnan(s.loc[25, "q25"]) and np.isnan(s.loc[25, "q75"])  # no band over one seed


def test_a_bin_weights_training_episodes_and_keeps_step_zero_apart(
    tmp_path: Path, make_run
) -> None:
    make_run(
        tmp_path,
        experiment="a_transfer_2+4_to_3",
        stage="finetune",
        condition="pretrained-2+4",
        backbone="gru",
        seed=0,
        total_steps=100,
        rows=[
            # one bin (width 25): 3 of 3 episodes on env1, 0 of 1 on env4 -> 75 %, not 50 %
            (10, "env1", "train_success_rate", 1.0),
            (10, "env1", "episodes", 3.0),
            (20, "env4", "train_success_rate", 0.0),
            (20, "env4", "episodes", 1.0),
            (100, "env4", "train_success_rate", 0.5),  # no episode count: weight 1
            (0, "env4", "success_rate", 0.8),  # before the first update: a bin of its own
            (20, "env4", "success_rate", 0.2),
            (100, "env4", "success_rate", 0.3),
            (100, "env4", "success_rate", 0.9),  # the same step again (a resume): last wins
        ],
    )
    curves = diagnostics.run_curves(load_runs(tmp_path), bins=4)
    train = _one(curves, "train_success_rate").set_index("bin")["value"]
    assert train[25] == pytest.approx(75.0)
    assert train[100] == pytest.approx(50.0)
    assert "episodes" not in set(curves["metric"])
    evals = _one(curves, "success_rate").set_index("bin")["value"]
    assert evals[0] == pytest.approx(80.0) and evals[25] == pytest.approx(20.0)
    assert evals[100] == pytest.approx(90.0)


def test_each_experiment_and_stage_has_its_own_bins(tmp_path: Path, make_run) -> None:
    for stage, steps in (("pretrain", 1000), ("finetune", 100)):
        make_run(
            tmp_path,
            experiment="a_transfer_2+4_to_3",
            stage=stage,
            condition="x",
            backbone="gru",
            seed=0,
            total_steps=steps,
            rows=[(steps // 4 * k, "all", "q_mean", float(k)) for k in range(1, 5)],
        )
    curves = diagnostics.run_curves(load_runs(tmp_path), bins=4)
    bins = curves.groupby("stage")["bin"].apply(list).to_dict()
    assert bins == {"finetune": [25, 50, 75, 100], "pretrain": [250, 500, 750, 1000]}


def test_no_training_metrics_and_bad_bins(tmp_path: Path, make_run) -> None:
    make_run(
        tmp_path,
        experiment="f_learning_env4",
        stage="scratch",
        condition="scratch",
        backbone="gru",
        seed=0,
        rows=[(100, "all", "critic_loss", 1.0)],
    )
    table = load_runs(tmp_path)
    empty = diagnostics.run_curves(table)
    assert empty.empty and list(empty.columns) == list(diagnostics.COLUMNS)
    assert diagnostics.summary(empty).empty
    with pytest.raises(ValueError, match="bins must be >= 1"):
        diagnostics.run_curves(table, bins=0)
