"""Smoke test of the backbone benchmark (morph.bench.backbones); it measures, it asserts no times."""

from __future__ import annotations

import pytest

from morph.bench.backbones import main


def test_benchmark_runs_and_reports_every_case(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--cases", "gru:tiny", "mlp:tiny", "gnn:tiny", "transformer:tiny"]
    argv += ["mlp:tiny:critic_layer_norm=false,hidden=8"]
    argv += ["--batch", "4", "--repeats", "1", "--iters", "1", "--warmup", "0", "--compare-gru"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    for case in ("gru:tiny", "mlp:tiny", "gnn:tiny", "transformer:tiny", "MaskedGRU static (used)"):
        assert case in out
    assert "mlp:tiny:critic_layer_norm=false,hidden=8" in out


@pytest.mark.parametrize(
    "argv",
    [
        ["--cases", "lstm:default"],
        ["--cases", "gru:huge"],
        ["--cases", "mlp:default:hiden=3"],
        ["--cases", "mlp:default:hidden=big"],
        ["--batch", "0"],
    ],
)
def test_benchmark_rejects_bad_arguments(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert "error" in capsys.readouterr().err
