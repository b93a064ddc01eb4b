"""``baselines/paper_results.csv``: the paper's numbers, transcribed, and consistent with the YAMLs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from analysis.tables import PAPER_COLUMNS, default_paper_results, load_paper_results
from morph.sweep import load_sweep

BASELINES = Path(__file__).resolve().parents[2] / "baselines"
PAPER_TEX = Path("/work/shared/seeds/000_6f7e4bf41e5046de.txt")
MODELS = (
    "Rec-SAC-Env1",
    "Rec-SAC-Env2",
    "Rec-SAC-Env3",
    "Rec-SAC-Env4",
    "Rec-SAC-Env5",
    "Rec-SAC-DR",
)


@pytest.fixture(scope="module")
def paper():
    return load_paper_results(default_paper_results())


def test_columns_and_domain_randomisation_table(paper) -> None:
    assert tuple(paper.columns) == PAPER_COLUMNS
    dr = paper[paper["source"] == "Table II"]
    table = dr.pivot_table(index="model", columns="eval_env", values="value")
    assert table.shape == (6, 9)
    assert sorted(table.index) == sorted(MODELS)
    assert list(table.columns) == [f"env{i}" for i in range(1, 10)]
    assert table.loc["Rec-SAC-DR", "env7"] == 85.0
    assert table.loc["Rec-SAC-Env1", "env1"] == 99.0
    assert table.loc["Rec-SAC-Env3", "env7"] == 4.0
    assert table.loc["Rec-SAC-Env5", "env8"] == 7.0
    assert table.loc["Rec-SAC-Env2", "env6"] == 99.5
    assert table.loc["Rec-SAC-Env4", "env9"] == 83.5


def test_section_v_a_numbers(paper) -> None:
    def value(condition: str, eval_env: str, metric: str = "success_rate_pct") -> float:
        rows = paper[
            (paper["condition"] == condition)
            & (paper["eval_env"] == eval_env)
            & (paper["metric"] == metric)
        ]
        assert len(rows) == 1, (condition, eval_env, metric)
        return float(rows["value"].iloc[0])

    assert value("train-2+4", "1-1") == 89.0
    assert value("train-2+4", "env1") == 92.5
    assert value("train-2+4", "env4") == 41.0
    assert value("train-4", "env4") == 21.5
    assert value("train-3", "env4") == 95.0
    assert value("train-3", "env1") == 51.0
    assert value("pretrained-3", "env1", "sample_complexity_improvement_pct") == 35.0
    assert value("pretrained-2", "env1", "sample_complexity_improvement_pct") == 2.0
    assert value("pretrained-4", "env4", "sample_complexity_reduction_factor") == 10.0


@pytest.mark.skipif(not PAPER_TEX.exists(), reason="the paper's source text is not on this machine")
def test_table_matches_the_paper_source(paper) -> None:
    text = PAPER_TEX.read_text()
    dr = paper[paper["source"] == "Table II"]
    for model in MODELS:
        line = next(ln for ln in text.splitlines() if re.search(rf"{model}\}}? &", ln))
        numbers = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?)\\%", line)]
        ours = dr[dr["model"] == model].sort_values(
            "eval_env", key=lambda s: s.str[3:].astype(int)
        )["value"]
        assert numbers == ours.tolist(), model


def test_every_paper_row_names_a_run_of_the_baselines(paper) -> None:
    cells = set()
    for name in (
        "a_transfer_2+4_to_3",
        "b_transfer_3_to_4",
        "c_sample_complexity",
        "d_domain_randomisation",
    ):
        for run in load_sweep(BASELINES / f"{name}.yaml").runs:
            evals = run.args.get("eval_envs", run.args["envs"]).split(",")
            for env in evals:
                cells.add((run.experiment, run.stage, run.tags["condition"], env))
    for row in paper.itertuples():
        assert (row.experiment, row.stage, row.condition, row.eval_env) in cells, row
