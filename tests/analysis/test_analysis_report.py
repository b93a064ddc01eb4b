"""``python -m analysis.report`` on synthetic run directories: files, numbers, provenance, gaps."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.report import main
from morph.run_dir import METRICS_FILE

STEPS = list(range(100, 1001, 100))
DR_ENVS = ("env1", "env4", "env7")


@pytest.fixture()
def runs_root(tmp_path: Path, make_run, crossing_curve) -> Path:
    root = tmp_path / "runs"
    a = "a_transfer_2+4_to_3"
    d = "d_domain_randomisation"
    for b_i, backbone in enumerate(("gru", "mlp")):
        for seed in range(3):
            make_run(
                root,
                experiment=a,
                stage="pretrain",
                condition="train-2+4",
                backbone=backbone,
                seed=seed,
                evals={"1.0-1.0": 0.9, "env1": 0.9, "env4": 0.4 + 0.01 * seed},  # labels as written
            )
            for cond, first in (("scratch", 800), ("pretrained-2+4", 300)):
                make_run(
                    root,
                    experiment=a,
                    stage="finetune",
                    condition=cond,
                    backbone=backbone,
                    seed=seed,
                    curve=crossing_curve(first + 100 * seed, STEPS),
                    target="env4",
                    evals={"env4": 0.9},
                )
            for c_i, cond in enumerate(("env1", "env4", "dr")):
                evals = {
                    m: 0.1 * (c_i + 1) + 0.05 * e_i + 0.01 * seed + 0.2 * b_i
                    for e_i, m in enumerate(DR_ENVS)
                }
                make_run(
                    root,
                    experiment=d,
                    stage="train",
                    condition=cond,
                    backbone=backbone,
                    seed=seed,
                    evals=evals,
                )
    make_run(
        root,
        experiment=d,
        stage="train",
        condition="dr",
        backbone="gru",
        seed=9,
        evals={"env1": 0.0},
        finished=False,
    )
    return root


def test_report_writes_figures_tables_and_provenance(runs_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    argv = [str(runs_root), "--out", str(out), "--reps", "20", "--bootstrap-seed", "1"]
    assert main(argv) == 0
    for stem in (
        "transfer_curves_a_transfer_2+4_to_3",
        "sample_complexity_a_transfer_2+4_to_3",
        "sample_complexity_ratio_a_transfer_2+4_to_3",
        "success_heatmap_d_domain_randomisation_train",
        "mean_success_d_domain_randomisation_train",
        "success_heatmap_a_transfer_2+4_to_3_pretrain",
        "training_diagnostics_a_transfer_2+4_to_3_finetune",
        "backbones_aggregates",
        "backbones_improvement_probability",
        "backbones_performance_profile",
    ):
        for ext in ("png", "pdf"):
            path = out / f"{stem}.{ext}"
            assert path.exists() and path.stat().st_size > 1000, path
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    cells = pd.read_csv(out / "condition_iqm.csv")  # per model and arm, over its seeds
    assert {"iqm_pct", "ci_low_pct", "ci_high_pct", "n"} <= set(cells.columns)
    command = "python -m analysis.report " + " ".join(argv)
    for md in out.glob("*.md"):
        assert command in md.read_text(), md.name
    provenance = (out / "PROVENANCE.md").read_text()
    assert (
        "d_domain_randomisation/train/gru-dr-s0" in provenance and "20 replications" in provenance
    )
    assert "gru-dr-s9" not in provenance  # unfinished: left out
    assert "left out 1 unfinished run" in (out / "report.md").read_text()

    # Numbers in the tables are the ones written, aggregated by hand.
    sc = pd.read_csv(out / "sample_complexity.csv").set_index(["backbone", "condition"])
    assert sc.loc[("gru", "scratch"), "median"] == 900.0  # first >= 0.9 at 800, 900, 1000
    assert sc.loc[("gru", "pretrained-2+4"), ["median", "q25", "q75"]].tolist() == [
        400.0,
        350.0,
        450.0,
    ]
    assert sc.loc[("gru", "pretrained-2+4"), "ratio_to_scratch"] == pytest.approx(400 / 900)
    comparison = pd.read_csv(out / "paper_comparison.csv")
    row = comparison[
        (comparison["model"] == "Rec-SAC-DR")
        & (comparison["eval_env"] == "env7")
        & (comparison["backbone"] == "mlp")
    ].iloc[0]
    assert row["paper"] == 85.0
    assert row["ours"] == pytest.approx(
        100 * np.mean([0.3 + 0.1 + 0.01 * s + 0.2 for s in range(3)])
    )
    zero_shot = comparison[
        (comparison["condition"] == "train-2+4")
        & (comparison["eval_env"] == "env4")
        & (comparison["backbone"] == "gru")
    ].iloc[0]
    assert (zero_shot["paper"], zero_shot["ours"]) == (41.0, pytest.approx(41.0))
    two_link = comparison[
        (comparison["condition"] == "train-2+4")
        & (comparison["eval_env"] == "1-1")  # the paper table's spelling of the run's 1.0-1.0
        & (comparison["backbone"] == "gru")
    ].iloc[0]
    assert (two_link["paper"], two_link["ours"]) == (89.0, pytest.approx(90.0))
    assert comparison["ours"].notna().all() and (comparison["n"] > 0).all()  # no empty rows
    assert "c_sample_complexity" not in set(comparison["experiment"])  # not run: left out
    assert len(comparison[comparison["experiment"] == "d_domain_randomisation"]) == 2 * 3 * 3
    not_run = (
        "Not in this report's runs (the paper's numbers that no selected run matches): "
        "a_transfer_2+4_to_3 / pretrain / train-4 (1 number); b_transfer_3_to_4 (all 2 numbers); "
        "c_sample_complexity (all 3 numbers); d_domain_randomisation / train / dr (6 numbers); "
    )  # ...; the dr agent ran on 3 of the 9 environments
    md = (out / "paper_comparison.md").read_text()
    assert md.count(not_run) == 1 and "nan" not in md
    assert not_run in (out / "report.md").read_text()
    dr_table = pd.read_csv(out / "success_table_d_domain_randomisation_train_gru.csv").set_index(
        "condition"
    )
    assert dr_table.loc["env4", "env7"] == pytest.approx(
        100 * np.mean([0.2 + 0.1 + 0.01 * s for s in range(3)])
    )
    assert list(dr_table.columns) == list(DR_ENVS)

    agg = pd.read_csv(out / "backbones_aggregates.csv").set_index(["backbone", "aggregate"])
    assert set(agg.index.get_level_values(0)) == {"gru", "mlp"}
    iqm = agg.loc[("mlp", "IQM")]
    assert iqm["ci_low_pct"] <= iqm["estimate_pct"] <= iqm["ci_high_pct"] and iqm["n_runs"] == 3
    final = pd.read_csv(out / "final_success.csv")
    # the per-seed table has one row per final_success cell, its n seeds filled in
    by_seed = pd.read_csv(out / "final_success_by_seed.csv", keep_default_na=False)
    assert len(by_seed) == len(final)
    seeds = [c for c in by_seed.columns if c.startswith("seed ")]
    assert (by_seed[seeds] != "").sum(axis=1).to_list() == final["n"].to_list()
    per_run = pd.read_csv(out / "final_success_runs.csv")
    assert per_run["success_pct"].mean() == pytest.approx(
        (final["mean_pct"] * final["n"]).sum() / final["n"].sum()
    )
    assert "## Final success (%) per seed" in (out / "report.md").read_text()
    # every cell of final_success is a task both backbones share, with 3 seeds each: the mean
    # over (run, task) is the mean of the cells' means, in % as in final_success
    assert agg.loc[("mlp", "Mean"), "estimate_pct"] == pytest.approx(
        final[final["backbone"] == "mlp"]["mean_pct"].mean()
    )
    curves = pd.read_csv(out / "transfer_curves.csv")
    assert curves["median_pct"].max() == pytest.approx(95.0)  # 0.95 written, in %
    poi = pd.read_csv(out / "backbones_improvement_probability.csv").iloc[0]
    # 14 tasks: on the 5 of a_* both backbones score the same (P = 0.5 each), on the 9 DR cells
    # mlp is 0.2 above gru for every seed (P = 0): P(gru > mlp) = 5 * 0.5 / 14
    assert (poi["x"], poi["y"]) == ("gru", "mlp")
    assert poi["probability"] == pytest.approx(2.5 / 14)
    assert poi["ci_low"] <= poi["probability"] <= poi["ci_high"]


def test_missing_pieces_are_noted_not_fatal(tmp_path: Path, make_run) -> None:
    root = tmp_path / "runs"
    make_run(
        root,
        experiment="d_domain_randomisation",
        stage="train",
        condition="dr",
        backbone="gru",
        seed=0,
        evals={"env1": 0.5, "env2": 0.7},
    )
    broken = make_run(
        root,
        experiment="d_domain_randomisation",
        stage="train",
        condition="env1",
        backbone="gru",
        seed=0,
        evals={"env1": 0.9, "env2": 0.1},
    )
    (broken / METRICS_FILE).write_text("garbage\n\x00\x01")
    out = tmp_path / "report"
    assert main([str(root), "--out", str(out), "--reps", "10"]) == 0
    report = (out / "report.md").read_text()
    assert "transfer curves and sample complexity: no run has a 'target' tag" in report
    assert "probability of improvement: needs two or more backbones; skipped" in report
    assert "lacks columns" in report
    assert (out / "success_heatmap_d_domain_randomisation_train.png").exists()
    assert not list(out.glob("transfer_curves_*.png"))


def test_empty_root_and_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "r"), "--reps", "5"]) == 2
    assert "no finished run (done.json) under" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # no empty report
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    assert main([str(tmp_path / "afile"), "--out", str(tmp_path / "r")]) == 2
    assert "is a file, not a directory" in capsys.readouterr().err
    paper = tmp_path / "nope.csv"
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "r"), "--paper", str(paper)]) == 2
    assert f"--paper {paper}" in capsys.readouterr().err
    assert main([str(tmp_path / "empty"), "--out", str(tmp_path / "r"), "--where", "size"]) == 2
    assert "--where expects KEY=VALUE" in capsys.readouterr().err


def test_a_where_that_matches_no_run_is_an_error(tmp_path: Path, make_run, capsys) -> None:
    root = tmp_path / "runs"
    make_run(root, experiment="d", stage="train", condition="dr", backbone="gru", seed=0,
             evals={"env1": 0.5})  # fmt: skip
    out = tmp_path / "r"
    assert main([str(root), "--out", str(out), "--where", "condition=rd"]) == 2
    err = capsys.readouterr().err
    assert "no finished run (done.json) under" in err and "--where condition=rd" in err
    assert not out.exists()


def test_model_labels_become_safe_file_names(tmp_path: Path, make_run) -> None:
    root = tmp_path / "runs"
    for seed in range(2):
        make_run(
            root,
            experiment="d",
            stage="train",
            condition="dr",
            backbone="gru",
            seed=seed,
            preset="paper",
            evals={"env1": 0.5, "env2": 0.7},
        )
    out = tmp_path / "report"
    assert main([str(root), "--out", str(out), "--reps", "10"]) == 0
    table = pd.read_csv(out / "success_table_d_train_gru-paper.csv")
    assert table.columns.tolist() == ["condition", "env1", "env2"]
    assert (out / "success_heatmap_d_train.png").stat().st_size > 1000


def test_init_from_under_the_root_is_shown_relative(tmp_path: Path, make_run) -> None:
    from analysis.load import load_runs

    root = tmp_path / "runs"
    pre = make_run(
        root, experiment="a", stage="pretrain", condition="train-4", backbone="gru", seed=0
    )
    ckpt = str((pre / "checkpoint.pt").resolve())
    make_run(
        root,
        experiment="a",
        stage="finetune",
        condition="p4",
        backbone="gru",
        seed=0,
        init_from=ckpt,
    )
    make_run(
        root,
        experiment="a",
        stage="finetune",
        condition="ext",
        backbone="gru",
        seed=1,
        init_from="/elsewhere/ckpt.pt",
    )
    # collected from the sweep's own root: the path names a run of this root from elsewhere
    make_run(
        root,
        experiment="a",
        stage="finetune",
        condition="copied",
        backbone="gru",
        seed=2,
        init_from="/sweep-root/a/pretrain/gru-train-4-s0/checkpoint.pt",
    )
    # a run of the same name under another experiment is not this root's run
    make_run(
        root,
        experiment="a",
        stage="finetune",
        condition="other-experiment",
        backbone="gru",
        seed=3,
        init_from="/sweep-root/b/pretrain/gru-train-4-s0/checkpoint.pt",
    )
    runs = load_runs(root).runs
    shown = dict(zip(runs["condition"], runs["init_from"], strict=True))
    assert shown["p4"] == "a/pretrain/gru-train-4-s0/checkpoint.pt"
    assert shown["ext"] == "/elsewhere/ckpt.pt"
    assert shown["other-experiment"] == "/sweep-root/b/pretrain/gru-train-4-s0/checkpoint.pt"
    assert shown["copied"] == "a/pretrain/gru-train-4-s0"


def test_canonical_env_matches_a_spec_and_the_label_a_run_writes() -> None:
    from analysis.tables import canonical_env

    assert canonical_env("1-1") == canonical_env("1.0-1.0") == "1.0-1.0"
    assert canonical_env("env4") == "env4"
    assert canonical_env("1-1-1") == "env4"  # the paper preset of three links of L
    assert canonical_env("random:n=2-4") == "random:n=2-4"  # not one arm: unchanged


def test_a_second_report_removes_what_only_the_first_wrote(runs_root: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert main([str(runs_root), "--out", str(out), "--reps", "20"]) == 0
    assert (out / "transfer_curves_a_transfer_2+4_to_3.png").exists()
    (out / "README.md").write_text("a page of the user's, beside the report\n")
    where = ["--where", "experiment=d_domain_randomisation"]
    assert main([str(runs_root), "--out", str(out), "--reps", "20", *where]) == 0
    assert not list(out.glob("transfer_curves_*"))  # only the first report had transfer runs
    assert (out / "success_heatmap_d_domain_randomisation_train.png").exists()
    assert (out / "README.md").read_text().startswith("a page of the user's")
    listed = (out / "PROVENANCE.md").read_text().partition("## Outputs")[2]
    assert sorted(p.name for p in out.iterdir() if p.name != "README.md") == sorted(
        line[2:].split(" ")[0] for line in listed.splitlines() if line.startswith("- ")
    )
    # A list edited by hand never deletes what the report did not write: a name given another
    # file's digest, a path outside the folder with its own.
    (tmp_path / "x.md").write_text("outside\n")
    x_digest = hashlib.sha256(b"outside\n").hexdigest()[:16]
    provenance = out / "PROVENANCE.md"
    text = provenance.read_text().replace(
        "- runs.md `", f"- ../x.md `sha256:{x_digest}`\n- README.md `"
    )
    provenance.write_text(text)
    assert main([str(runs_root), "--out", str(out), "--reps", "20", *where]) == 0
    assert (out / "README.md").exists() and (tmp_path / "x.md").exists()


def test_the_commit_is_read_before_any_output_is_written(
    runs_root: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A rebuild rewrites tracked outputs; read after them, every rebuilt report read "+dirty".
    import analysis.report

    out = tmp_path / "report"
    seen: list[list[str]] = []

    def commit() -> str:
        seen.append(sorted(p.name for p in out.glob("*")) if out.exists() else [])
        return "abc1234"

    monkeypatch.setattr(analysis.report, "git_commit", commit)
    where = ["--where", "experiment=d_domain_randomisation"]
    assert main([str(runs_root), "--out", str(out), "--reps", "20", *where]) == 0
    assert seen == [[]]
    assert "commit abc1234\n" in (out / "PROVENANCE.md").read_text()


def test_same_task_compares_two_conditions_models_on_one_task(
    tmp_path: Path, make_run, capsys
) -> None:
    root = tmp_path / "runs"
    d = "d_domain_randomisation"
    for seed in range(3):
        for cond, units, rate in (("dr", "metres", 0.7), ("dr-reach", "reach", 0.99)):
            make_run(root, experiment=d, stage="train", condition=cond, backbone="gru",
                     seed=seed, evals={"env1": 0.95, "env6": rate - 0.01 * seed},
                     config={"sac": {"token_units": units}})  # fmt: skip
    out = tmp_path / "report"
    argv = [str(root), "--out", str(out), "--reps", "20", "--same-task", "dr-reach=dr"]
    assert main(argv) == 0
    agg = pd.read_csv(out / "backbones_aggregates.csv")
    iqm = agg[agg["aggregate"] == "IQM"].set_index("backbone")
    assert set(iqm.index) == {"gru", "gru+reach"} and set(iqm["n_runs"]) == {3}
    assert iqm.loc["gru+reach", "estimate_pct"] > iqm.loc["gru", "estimate_pct"]
    assert (out / "backbones_improvement_probability.csv").exists()
    assert "condition 'dr-reach' read as 'dr'" in (out / "report.md").read_text()
    make_run(root, experiment=d, stage="train", condition="dr-other", backbone="gru", seed=0,
             evals={"env1": 0.9, "env6": 0.5}, config={"sac": {"token_units": "metres"}})  # fmt: skip
    for bad, why in (
        ("dr-reach=nope", "no run has condition 'nope'"),
        ("dr=dr", "must be two conditions"),
        ("dr-other=dr", "model(s) ['gru'] have runs in both"),
    ):
        capsys.readouterr()
        assert main([str(root), "--out", str(out), "--same-task", bad]) == 2
        assert why in capsys.readouterr().err


def test_arms_keeps_one_split_of_the_test_arms(tmp_path: Path, make_run, capsys) -> None:
    root = tmp_path / "runs"
    h = "h_extrapolation"
    evals = {"1.0-1.0": 0.95, "1.0-1.0-1.0-1.0-1.0": 0.4, "0.25-0.25-0.25": 0.1}
    for seed in range(2):
        make_run(root, experiment=h, stage="train", condition="random-2-4", backbone="gru",
                 seed=seed, evals=evals)  # fmt: skip
    out = tmp_path / "links"
    argv = [str(root), "--out", str(out), "--reps", "20", "--arms", "1-1-1-1-1,0.25-0.25-0.25"]
    assert main(argv) == 0
    final = pd.read_csv(out / "final_success.csv")
    assert set(final["morphology"]) == {"1.0-1.0-1.0-1.0-1.0", "0.25-0.25-0.25"}
    agg = pd.read_csv(out / "backbones_aggregates.csv")
    mean = agg[agg["aggregate"] == "Mean"]
    assert mean["n_tasks"].tolist() == [2]
    assert mean["estimate_pct"].iloc[0] == pytest.approx(25.0)
    assert "(--arms)" in (out / "report.md").read_text()
    capsys.readouterr()
    assert main([str(root), "--out", str(out), "--arms", "1-1-1-1-1-1"]) == 2
    err = capsys.readouterr().err
    assert "no run was evaluated on 1-1-1-1-1-1" in err and "0.25-0.25-0.25" in err
