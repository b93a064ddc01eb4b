"""Statistics against values computed by hand (and by scipy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from analysis import aggregate, stats
from analysis.load import load_runs

STEPS = list(range(50, 1001, 50))


def test_steps_to_threshold_and_censoring() -> None:
    assert stats.steps_to_threshold([10, 20, 30], [0.5, 0.9, 0.95], 0.9, 99) == (20.0, True)
    assert stats.steps_to_threshold([10, 20, 30], [0.5, 0.89, 0.7], 0.9, 99) == (99.0, False)


@pytest.fixture()
def transfer_root(tmp_path: Path, make_run, crossing_curve) -> Path:
    # scratch reaches 90 % at 100, 200, 300, 400; pretrained at 50, 100, 150 and never (censored)
    for seed, first in enumerate([100, 200, 300, 400]):
        make_run(
            tmp_path,
            experiment="x",
            stage="ft",
            condition="scratch",
            backbone="gru",
            seed=seed,
            curve=crossing_curve(first, STEPS),
            target="env4",
            evals={"env4": 0.9},
        )
    for seed, first in enumerate([50, 100, 150, 10_000]):
        make_run(
            tmp_path,
            experiment="x",
            stage="ft",
            condition="pretrained-4",
            backbone="gru",
            seed=seed,
            curve=crossing_curve(first, STEPS),
            target="env4",
            evals={"env4": 0.8 + 0.05 * seed},
            total_steps=1000,
        )
    return tmp_path


def test_sample_complexity_median_iqr_and_ratio_by_hand(transfer_root: Path) -> None:
    table = load_runs(transfer_root)
    curves = stats.align_curves(stats.target_curves(table))
    per_run = stats.sample_complexity(curves, table, 0.9)
    scratch = per_run[per_run["condition"] == "scratch"].sort_values("seed")
    assert scratch["steps"].tolist() == [100.0, 200.0, 300.0, 400.0]
    pre = per_run[per_run["condition"] == "pretrained-4"].sort_values("seed")
    assert pre["steps"].tolist() == [
        50.0,
        100.0,
        150.0,
        1000.0,
    ]  # the last one censored at its length
    assert pre["reached"].tolist() == [True, True, True, False]
    # wall_time is step / 100 in these runs; the censored one counts its whole wall time
    assert scratch["seconds"].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert pre["seconds"].tolist() == [0.5, 1.0, 1.5, 10.0]
    summary = stats.summarise_sample_complexity(per_run).set_index("condition")
    assert summary.loc["scratch", ["median_s", "q25_s", "q75_s"]].tolist() == [2.5, 1.75, 3.25]
    assert summary.loc["pretrained-4", "median_s"] == pytest.approx(1.25)
    # linear-interpolated percentiles of [100, 200, 300, 400]: 175, 250, 325
    assert summary.loc["scratch", ["median", "q25", "q75"]].tolist() == [250.0, 175.0, 325.0]
    # [50, 100, 150, 1000]: median 125, q25 = 50 + 0.75 * 50 = 87.5, q75 = 150 + 0.25 * 850 = 362.5
    assert summary.loc["pretrained-4", ["median", "q25", "q75"]].tolist() == [125.0, 87.5, 362.5]
    assert summary.loc["pretrained-4", "n_reached"] == 3 and summary.loc["pretrained-4", "n"] == 4
    assert summary.loc["pretrained-4", "ratio_to_scratch"] == pytest.approx(0.5)
    assert summary.loc["pretrained-4", "improvement_pct"] == pytest.approx(50.0)
    assert summary.loc["pretrained-4", "reduction_factor"] == pytest.approx(2.0)
    assert not summary["median_censored"].any()


def test_censored_median_gives_no_ratio(tmp_path: Path, make_run, crossing_curve) -> None:
    for seed, first in enumerate([100, 200]):
        make_run(
            tmp_path,
            experiment="x",
            stage="ft",
            condition="scratch",
            backbone="gru",
            seed=seed,
            curve=crossing_curve(first, STEPS),
            target="env4",
        )
    for seed, first in enumerate([50, 10_000]):  # one of two never gets there
        make_run(
            tmp_path,
            experiment="x",
            stage="ft",
            condition="pretrained",
            backbone="gru",
            seed=seed,
            curve=crossing_curve(first, STEPS),
            target="env4",
        )
    table = load_runs(tmp_path)
    summary = stats.summarise_sample_complexity(
        stats.sample_complexity(stats.target_curves(table), table)
    ).set_index("condition")
    assert summary.loc["pretrained", "median"] == pytest.approx((50 + 1000) / 2)  # a lower bound
    assert bool(summary.loc["pretrained", "median_censored"]) and not bool(
        summary.loc["scratch", "median_censored"]
    )
    assert np.isnan(summary.loc["pretrained", "ratio_to_scratch"])
    assert summary.loc["scratch", "ratio_to_scratch"] == 1.0


def test_a_run_stopped_early_that_never_got_there_counts_its_trained_steps(
    tmp_path: Path, make_run, crossing_curve
) -> None:
    from morph.atomic import atomic_write_json

    kwargs = dict(experiment="x", stage="ft", condition="scratch", backbone="gru", target="env4")
    stopped = make_run(tmp_path, seed=0, curve=crossing_curve(10_000, STEPS), **kwargs)
    atomic_write_json(stopped / "done.json", {"step": 600, "stopped_by": "max_wall_time"})
    make_run(tmp_path, seed=1, curve=crossing_curve(10_000, STEPS), **kwargs)  # no step in done
    table = load_runs(tmp_path)
    per_run = stats.sample_complexity(stats.target_curves(table), table).set_index("seed")
    assert not per_run["reached"].any()
    assert per_run.loc[0, "budget"] == per_run.loc[0, "steps"] == 600  # what it trained
    assert per_run.loc[1, "budget"] == 1000  # its total_steps


def test_curve_quantiles_by_hand(transfer_root: Path) -> None:
    table = load_runs(transfer_root)
    q = stats.quantile_curves(stats.align_curves(stats.target_curves(table)))
    row = q[(q["condition"] == "scratch") & (q["step"] == 200)].iloc[0]
    # at step 200 the four scratch seeds read 0.95, 0.95, 0.5*200/300, 0.5*200/400
    values = np.array([0.95, 0.95, 1 / 3, 0.25])
    assert row["n"] == 4
    assert row["median_pct"] == pytest.approx(100 * np.median(values))  # success in %
    assert (row["q25_pct"], row["q75_pct"]) == pytest.approx(
        tuple(100 * np.percentile(values, [25, 75]))
    )


def test_align_curves_interpolates_inside_each_run(tmp_path: Path, make_run) -> None:
    make_run(
        tmp_path,
        experiment="x",
        stage="ft",
        condition="scratch",
        backbone="gru",
        seed=0,
        curve=[(100, 0.0), (300, 1.0)],
        target="env4",
    )
    make_run(
        tmp_path,
        experiment="x",
        stage="ft",
        condition="scratch",
        backbone="gru",
        seed=1,
        curve=[(100, 0.2), (200, 0.4), (400, 0.8)],
        target="env4",
    )
    aligned = stats.align_curves(stats.target_curves(load_runs(tmp_path)))
    s0 = aligned[aligned["seed"] == 0].set_index("step")["value"]
    assert s0.to_dict() == {100: 0.0, 200: 0.5, 300: 1.0}  # no value at 400: never extrapolated
    s1 = aligned[aligned["seed"] == 1].set_index("step")["value"]
    assert s1.to_dict() == pytest.approx({100: 0.2, 200: 0.4, 300: 0.6, 400: 0.8})


def test_final_success_mean_and_quartiles(transfer_root: Path) -> None:
    final = stats.final_success(load_runs(transfer_root)).set_index("condition")
    assert final.loc["pretrained-4", "mean_pct"] == pytest.approx(
        100 * np.mean([0.8, 0.85, 0.9, 0.95])
    )
    assert final.loc["pretrained-4", "q25_pct"] == pytest.approx(
        100 * np.percentile([0.8, 0.85, 0.9, 0.95], 25)
    )
    assert final.loc["scratch", "n"] == 4


def test_final_success_runs_keep_each_seed_and_its_interval(transfer_root: Path) -> None:
    runs = stats.final_success_runs(load_runs(transfer_root))
    pre = runs[runs["condition"] == "pretrained-4"].set_index("seed")
    assert list(pre.index) == [0, 1, 2, 3]
    assert pre["success_pct"].to_list() == pytest.approx([80.0, 85.0, 90.0, 95.0])
    assert (pre["ci_low_pct"] == 0.0).all() and (pre["ci_high_pct"] == 100.0).all()
    assert (pre["episodes"] == 200).all()


def test_seed_columns_one_column_per_seed_and_blank_where_missing(tmp_path: Path, make_run) -> None:
    for seed, value in [(0, 0.5), (2, 0.25)]:
        make_run(
            tmp_path,
            experiment="x",
            stage="s",
            condition="a",
            backbone="gru",
            seed=seed,
            evals={"env4": value},
        )
    make_run(
        tmp_path,
        experiment="x",
        stage="s",
        condition="b",
        backbone="gru",
        seed=1,
        evals={"env4": 1.0},
    )
    wide = stats.seed_columns(stats.final_success_runs(load_runs(tmp_path)))
    wide = wide.set_index("condition")
    assert [c for c in wide.columns if c.startswith("seed")] == ["seed 0", "seed 1", "seed 2"]
    assert wide.loc["a", "seed 0"] == "50.0 [0.0, 100.0]"
    assert wide.loc["a", "seed 1"] == ""  # condition a has no seed 1: left empty, not zero
    assert wide.loc["a", "seed 2"] == "25.0 [0.0, 100.0]"
    assert wide.loc["b", "seed 1"] == "100.0 [0.0, 100.0]"


def test_seed_columns_join_rather_than_drop_two_runs_of_one_cell() -> None:
    runs = pd.DataFrame(
        [
            {
                **dict.fromkeys(stats.FINAL_KEYS, "k"),
                "seed": 0,
                "run": r,
                "episodes": 200,
                "success_pct": v,
                "ci_low_pct": v - 1,
                "ci_high_pct": v + 1,
            }
            for r, v in [("r1", 10.0), ("r2", 20.0)]
        ]
    )
    wide = stats.seed_columns(runs)
    assert wide["seed 0"].item() == "10.0 [9.0, 11.0] / 20.0 [19.0, 21.0]"


def test_iqm_equals_trimmed_mean_and_is_reproducible() -> None:
    scores = np.arange(1.0, 9.0).reshape(4, 2) / 10.0  # [runs, tasks]
    point, _, _ = aggregate.aggregate_intervals({"a": scores}, reps=50, seed=3)
    iqm = point[point["aggregate"] == "IQM"]["estimate"].item()
    assert iqm == pytest.approx(scipy.stats.trim_mean(scores.ravel(), 0.25))
    assert iqm == pytest.approx(np.mean([0.3, 0.4, 0.5, 0.6]))  # the middle half of 0.1..0.8
    mean = point[point["aggregate"] == "Mean"]["estimate"].item()
    assert mean == pytest.approx(0.45)
    state = np.random.get_state()[1].copy()
    again, _, _ = aggregate.aggregate_intervals({"a": scores}, reps=50, seed=3)
    other, _, _ = aggregate.aggregate_intervals({"a": scores}, reps=50, seed=4)
    assert np.array_equal(np.random.get_state()[1], state)  # the global generator is restored
    assert again[["ci_low", "ci_high"]].equals(point[["ci_low", "ci_high"]])
    assert not other[["ci_low", "ci_high"]].equals(point[["ci_low", "ci_high"]])
    row = point[point["aggregate"] == "IQM"].iloc[0]
    assert row["ci_low"] <= iqm <= row["ci_high"]


def test_probability_of_improvement_by_hand() -> None:
    x = np.array([[0.9, 0.8], [0.95, 0.85], [0.99, 0.9]])  # [runs, tasks]
    y = x - 0.5
    table, probs, cis = aggregate.improvement_probabilities(
        {"better": x, "worse": y}, reps=20, seed=0
    )
    assert probs == {"better,worse": 1.0}
    assert table.iloc[0][["x", "y"]].tolist() == ["better", "worse"]
    # one task, no ties: a beats b in 3 of the 4 (a, b) pairs, so P = 0.75 (Mann-Whitney U / (n*m))
    _, p2, _ = aggregate.improvement_probabilities(
        {"a": np.array([[1.0], [3.0]]), "b": np.array([[2.0], [0.0]])}, reps=10, seed=0
    )
    assert p2["a,b"] == pytest.approx(0.75)


def test_score_matrices_use_shared_tasks_and_seeds(tmp_path: Path, make_run) -> None:
    for b in ("gru", "mlp"):
        for seed in range(3):
            evals = {"env1": 0.1 * seed, "env2": 0.5}
            if b == "gru":
                evals["env9"] = 1.0  # only gru has env9: left out
            make_run(
                tmp_path,
                experiment="d",
                stage="train",
                condition="dr",
                backbone=b,
                seed=seed,
                evals=evals,
            )
    s = aggregate.score_matrices(load_runs(tmp_path))
    assert s.tasks == (("d", "train", "dr", "", "env1"), ("d", "train", "dr", "", "env2"))
    assert s.scores["gru"].shape == (3, 2)
    assert np.allclose(s.scores["mlp"][:, 0], [0.0, 10.0, 20.0])  # success in %
    assert any("not shared" in n for n in s.notes)


def test_presets_are_different_models(tmp_path: Path, make_run) -> None:
    for seed, preset in enumerate(("paper", "default", None)):  # None: as "default"
        make_run(
            tmp_path,
            experiment="a",
            stage="pretrain",
            condition="train-4",
            backbone="gru",
            seed=seed,
            preset=preset,
            evals={"env4": 0.5 if preset == "paper" else 0.1},
        )
    table = load_runs(tmp_path)
    assert sorted(table.runs["backbone"]) == ["gru", "gru", "gru[paper]"]
    final = stats.final_success(table).set_index("backbone")
    assert final.loc["gru[paper]", "mean_pct"] == pytest.approx(50.0)
    assert final.loc["gru", "n"] == 2 and final.loc["gru", "mean_pct"] == pytest.approx(10.0)


def test_optimality_gap_is_taken_against_100_percent() -> None:
    scores = np.array([[20.0, 90.0], [60.0, 110.0]])  # [runs, tasks], success in %
    point, _, _ = aggregate.aggregate_intervals({"a": scores}, reps=10, seed=0)
    gap = point[point["aggregate"] == "Optimality gap"]["estimate"].item()
    assert gap == pytest.approx(np.mean([80.0, 10.0, 40.0, 0.0]))


def test_one_seed_has_no_interval(tmp_path: Path, make_run, crossing_curve) -> None:
    for backbone, seeds in (("gru", [0, 1, 2]), ("mlp", [0])):
        for seed in seeds:
            make_run(
                tmp_path,
                experiment="x",
                stage="ft",
                condition="scratch",
                backbone=backbone,
                seed=seed,
                curve=crossing_curve(200 + 100 * seed, STEPS),
                target="env4",
                evals={"env4": 0.5 + 0.1 * seed, "env1": 0.2},
            )
    table = load_runs(tmp_path)
    final = stats.final_success(table).set_index(["backbone", "morphology"])
    assert final.loc[("mlp", "env4"), "n"] == 1
    assert final.loc[("mlp", "env4"), "median_pct"] == pytest.approx(50.0)
    assert final.loc[("mlp", "env4"), ["q25_pct", "q75_pct"]].isna().all()  # not [50, 50]
    assert final.loc[("gru", "env4"), ["q25_pct", "q75_pct"]].notna().all()
    curves = stats.align_curves(stats.target_curves(table))
    q = stats.quantile_curves(curves)
    assert q[q["backbone"] == "mlp"][["q25_pct", "q75_pct"]].isna().all().all()
    summary = stats.summarise_sample_complexity(stats.sample_complexity(curves, table))
    one = summary[summary["backbone"] == "mlp"].iloc[0]
    assert one["median"] == 200.0 and np.isnan(one["q25"]) and np.isnan(one["q75"])

    s = aggregate.score_matrices(table)
    agg, _, interval = aggregate.aggregate_intervals(s.scores, reps=20, seed=0)
    mlp = agg[agg["group"] == "mlp"]
    assert mlp["estimate"].notna().all() and mlp[["ci_low", "ci_high"]].isna().all().all()
    assert np.isnan(interval["mlp"]).all() and not np.isnan(interval["gru"]).any()
    poi, _, cis = aggregate.improvement_probabilities(s.scores, reps=20, seed=0)
    assert poi[["ci_low", "ci_high"]].isna().all().all() and poi.iloc[0]["n_y"] == 1
    _, bands = aggregate.performance_profiles(s.scores, np.linspace(0, 100, 5), reps=20, seed=0)
    assert set(bands) == {"gru"}


def test_markdown_says_no_interval_for_one_seed() -> None:
    from analysis.tables import to_markdown

    frame = pd.DataFrame(
        {"cell": ["a", "b"], "n": [1, 3], "q25_pct": [np.nan, 12.34], "q75_pct": [np.nan, 56.78]}
    )
    md = to_markdown(frame, "t", "f")
    assert md.count("n = 1: no interval") == 2
    assert "12.3" in md and "56.8" in md and "nan" not in md


def test_auc_scores_are_the_mean_periodic_success(tmp_path: Path, make_run) -> None:
    for b, level in (("gru", 0.8), ("mlp", 0.2)):
        for seed in range(2):
            curve = [(1000, 0.0), (2000, level), (3000, level + 0.1 * seed)]
            make_run(tmp_path, experiment="f", stage="scratch", condition="scratch", backbone=b,
                     seed=seed, target="env4", curve=curve, evals={"env4": 0.0})  # fmt: skip
    table = load_runs(tmp_path)
    auc = aggregate.score_matrices(table, score="auc")
    assert auc.tasks == (("f", "scratch", "scratch", "", "env4"),)
    assert np.allclose(auc.scores["gru"][:, 0], [100 * 1.6 / 3, 100 * 1.7 / 3])
    assert np.allclose(auc.scores["mlp"][:, 0], [100 * 0.4 / 3, 100 * 0.5 / 3])
    final = aggregate.score_matrices(table)  # the final evaluation: 0 for both
    assert np.allclose(final.scores["gru"], 0.0) and np.allclose(final.scores["mlp"], 0.0)
    with pytest.raises(ValueError, match="score must be one of"):
        aggregate.score_matrices(table, score="best")


def test_auc_counts_an_evaluation_at_a_step_once(tmp_path: Path, make_run) -> None:
    """A run stopped by its wall clock right after a periodic evaluation, or resumed after its
    final one, has two evaluations at its last step: the later one counts, once."""
    curve = [(1000, 0.0), (2000, 0.6), (2000, 0.9)]
    make_run(tmp_path, experiment="f", stage="scratch", condition="scratch", backbone="gru",
             seed=0, target="env4", curve=curve, evals={"env4": 0.9})  # fmt: skip
    auc = aggregate.score_matrices(load_runs(tmp_path), score="auc")
    assert np.allclose(auc.scores["gru"][:, 0], [100 * 0.9 / 2])


def test_condition_intervals_are_each_cells_iqm_over_its_seeds(tmp_path: Path, make_run) -> None:
    # gru: four seeds on env4 (10, 20, 30, 90 %) and on env1; mlp: one seed.
    for backbone, values in (("gru", [0.1, 0.2, 0.3, 0.9]), ("mlp", [0.5])):
        for seed, v in enumerate(values):
            make_run(
                tmp_path,
                experiment="x",
                stage="ft",
                condition="scratch",
                backbone=backbone,
                seed=seed,
                evals={"env4": v, "env1": 1.0 - v},
            )
    cells = aggregate.condition_intervals(load_runs(tmp_path), reps=200, seed=0)
    cells = cells.set_index(["backbone", "morphology"])
    assert len(cells) == 4
    gru = cells.loc[("gru", "env4")]
    assert gru["n"] == 4
    assert gru["iqm_pct"] == pytest.approx(25.0)  # the middle half: 20 and 30 %
    assert gru["iqm_pct"] == pytest.approx(scipy.stats.trim_mean([10, 20, 30, 90], 0.25))
    assert 10.0 <= gru["ci_low_pct"] < 25.0 < gru["ci_high_pct"] <= 90.0
    assert cells.loc[("gru", "env1"), "iqm_pct"] == pytest.approx(75.0)
    mlp = cells.loc[("mlp", "env4")]
    assert mlp["n"] == 1 and mlp["iqm_pct"] == pytest.approx(50.0)
    assert np.isnan(mlp["ci_low_pct"]) and np.isnan(mlp["ci_high_pct"])  # no interval over one
    again = aggregate.condition_intervals(load_runs(tmp_path), reps=200, seed=0)
    assert again.set_index(["backbone", "morphology"]).equals(cells)  # seeded
