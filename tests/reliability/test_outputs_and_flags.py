"""Item 7 of issue 13 (the rest): ``morph.evaluate`` names its CSV after what it evaluated (it
wrote ``eval-zero-shot.csv`` whatever ``--envs`` was, each evaluation overwriting the last), and a
sweep YAML accepts every flag of ``morph.train``, read from its parser (it had a second list
that lacked ``log_every`` and others)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from morph import evaluate, train
from morph.sweep import SpecError, load_sweep
from morph.sweep.schema import train_flags

from .tiny import TINY_RUN


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("evaluate") / "run"
    assert train.main([*TINY_RUN, "--total-steps", "100", "--run-dir", str(run)]) == 0
    return run


def _morphologies(path: Path) -> list[str]:
    with path.open(newline="") as f:
        return [row["morphology"] for row in csv.DictReader(f)]


def test_evaluate_names_the_csv_after_the_envs(run: Path) -> None:
    assert evaluate.main([str(run), "--envs", "env4", "--episodes", "1"]) == 0
    assert evaluate.main([str(run), "--envs", "env5,env4", "--episodes", "1"]) == 0
    assert _morphologies(run / "eval-env4.csv") == ["env4"]
    assert _morphologies(run / "eval-env5_env4.csv") == ["env5", "env4"]
    assert not (run / "eval-zero-shot.csv").exists()
    assert _morphologies(run / "eval.csv") == ["env4"]  # the run's own, untouched


def test_default_out_keeps_long_names_short_and_distinct(tmp_path: Path) -> None:
    many = [f"1-{i}" for i in range(1, 40)]
    a = evaluate.default_out(tmp_path, many)
    b = evaluate.default_out(tmp_path, [*many, "env1"])
    assert a != b and a.parent == tmp_path and len(a.name) < 110
    assert evaluate.default_out(tmp_path / "checkpoint.pt", ["env4"]) == tmp_path / "eval-env4.csv"


def _yaml(tmp_path: Path, args: str) -> Path:
    path = tmp_path / "exp.yaml"
    path.write_text(
        "experiment: exp\n"
        f"args: {{backbone: gru, envs: env4, seed: 0, {args}}}\n"
        "stages: [{name: s}]\n"
    )
    return path


def test_the_sweep_accepts_every_training_flag(tmp_path: Path) -> None:
    parser_options = {
        o for a in train.build_parser()._actions for o in a.option_strings if o.startswith("--")
    }
    managed = {"--help", "--set", "--run-dir", "--init-from", "--tag", "--resume"}
    negated = {f"--no-{f.option[2:]}" for f in train_flags().values() if f.kind == "boolean"}
    assert {f.option for f in train_flags().values()} | managed | negated == parser_options
    run = load_sweep(
        _yaml(tmp_path, "log_every: 500, eval_at_start: true, compile: false, threads: 2")
    ).runs[0]
    args = run.command_args(tmp_path)
    for expected in (["--log-every", "500"], ["--eval-at-start"], ["--no-compile"]):
        i = args.index(expected[0])
        assert args[i : i + len(expected)] == expected
    assert train.build_parser().parse_args(args).log_every == 500  # morph.train takes them


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ("total_steps: abc", "expected int for --total-steps; got 'abc'"),
        ("finetune: half", "expected one of ['full', 'frozen-trunk', 'heads']"),
        ("compile: 1", "a switch takes true or false"),
        ("log_evry: 5", "unknown training argument 'log_evry'"),
    ],
)
def test_bad_flag_values_are_refused_when_the_yaml_is_read(
    tmp_path: Path, args: str, message: str
) -> None:
    with pytest.raises(SpecError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_sweep(_yaml(tmp_path, args))
