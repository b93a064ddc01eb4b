"""``python -m morph.bench update`` runs end to end (no timing is asserted)."""

from __future__ import annotations

import re

import pytest

from morph.bench import __main__ as dispatcher
from morph.bench import update as update_bench
from morph.bench.update import main, synthetic_batch
from morph.sac import SACConfig


def test_update_benchmark_runs_and_reports_medians(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["update", "--backbone", "mlp", "--preset", "tiny", "--batch-size", "16"]
    argv += ["--warmup", "1", "--repeats", "2", "--num-envs", "3"]
    assert dispatcher.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    assert lines[0].startswith("mlp/tiny on cpu")
    assert re.match(r"update: median [\d.]+ ms \(IQR .*n=2\), [\d.]+ updates/s", lines[1])
    assert re.match(r"act \(K=3\): median [\d.]+ ms", lines[2])


@pytest.mark.parametrize(
    "argv",
    [
        ["--backbone", "lstm"],
        ["--backbone", "mlp", "--preset", "huge"],
        ["--repeats", "0"],
        ["--alpha-mode", "sometimes"],
        ["--device", "tpu"],
        ["--n-max", "3", "--min-links", "4"],
        ["--min-links", "0"],
        ["--n-max", "6", "--min-links", "3", "--max-links", "2"],
        ["--n-max", "4", "--max-links", "5"],
    ],
)
def test_bad_arguments_are_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2 and "error:" in capsys.readouterr().err


def test_synthetic_batch_follows_the_layout() -> None:
    b = synthetic_batch(64, 5, seed=3)
    n = b.mask.sum(-1)
    assert n.min() >= 1 and n.max() <= 5
    assert not (b.mask[:, 1:] & ~b.mask[:, :-1]).any()  # real links first
    assert (b.tokens[~b.mask] == 0).all() and (b.actions[~b.mask] == 0).all()
    assert (b.group == n - 1).all()
    full = synthetic_batch(16, 4, seed=3, min_links=4)
    assert full.mask.all() and (full.group == 3).all()
    short = synthetic_batch(64, 6, seed=3, min_links=2, max_links=4)  # slots 5-6 never real
    assert short.mask.shape == (64, 6) and not short.mask[:, 4:].any()
    assert set(short.mask.sum(-1).tolist()) == {2, 3, 4}


def test_a_preset_variant_is_timed(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--backbone", "gnn", "--preset", "tiny", "--set", "graph=sparse", "--n-max", "3",
            "--batch-size", "8", "--warmup", "0", "--repeats", "1", "--num-envs", "2"]  # fmt: skip
    assert main(argv) == 0
    assert "gnn/tiny graph=sparse" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--backbone", "gnn", "--set", "no_such_field=1"])


def test_compile_times_the_compiled_update(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    seen: list[bool] = []
    real = update_bench.SACAgent

    def spy(*args: object, **kwargs: object) -> object:
        seen.append(next(a for a in args if isinstance(a, SACConfig)).compile)
        return real(*args, **kwargs)

    monkeypatch.setattr(update_bench, "SACAgent", spy)
    monkeypatch.setattr(update_bench, "time_calls", lambda fn, **_: [1e-3])  # (no compiling)
    argv = ["--backbone", "mlp", "--preset", "tiny", "--n-max", "2", "--batch-size", "4",
            "--num-envs", "2", "--compile"]  # fmt: skip
    assert main(argv) == 0 and seen == [True]
    assert "mlp/tiny compiled on cpu" in capsys.readouterr().out


def test_compare_times_every_case_against_the_first(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--n-max", "3", "--batch-size", "8", "--warmup", "0", "--repeats", "1",
            "--rounds", "2", "--compare", "gru:tiny", "gnn:tiny,conv=gated,hidden=4"]  # fmt: skip
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and "2 interleaved rounds of 1" in lines[0]
    assert lines[1].startswith("gru:tiny: median") and "x1.00 the first" in lines[1]
    assert lines[2].startswith("gnn:tiny,conv=gated,hidden=4: median") and "n=2" in lines[2]


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("lstm", "unknown backbone 'lstm'"),
        ("gnn:huge", "has no preset 'huge'"),
        ("gnn,fast", "expected FIELD=VALUE, 'compile' or 'fused'"),
        ("gnn,no_such_field=1", "no_such_field"),
    ],
)
def test_compare_refuses_a_bad_case(
    case: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        main(["--compare", case])
    assert message in capsys.readouterr().err


def test_parse_case_reads_preset_overrides_and_compile() -> None:
    case = update_bench.parse_case("transformer:tiny,layers=2,compile")
    assert (case.backbone, case.preset, case.overrides, case.compile) == (
        "transformer", "tiny", ("layers=2",), True,
    )  # fmt: skip
    assert case.label == "transformer:tiny,layers=2,compile"
    assert update_bench.parse_case("gru").label == "gru:default"
    fused = update_bench.parse_case("mlp:tiny,fused,compile")
    assert (fused.compile, fused.fused, fused.label) == (True, True, "mlp:tiny,compile,fused")
    assert not case.fused
