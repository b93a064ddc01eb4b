"""Smoke test of ``python -m morph.bench env`` (a tiny run) and of the subcommand dispatcher."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from morph import bench
from morph.bench import __main__ as dispatcher
from morph.bench import env as env_bench


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))


def test_tiny_env_benchmark(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    argv = ["--quick", "--ns", "2", "3", "--k", "2", "--steps", "10", "--json", str(out)]
    assert dispatcher.main(["env", *argv]) == 0
    printed = capsys.readouterr().out
    assert "env steps/s" in printed and "vec shared K=2" in printed and "dantzig" in printed
    results = json.loads(out.read_text())
    assert [r["n_links"] for r in results["rows"]] == [2, 3]
    for row in results["rows"]:
        for key in (
            "step_us",
            "substeps_per_s",
            "bare_us",
            "env_steps_per_s",
            "vec_shared_arm_steps_per_s",
            "vec_per_arm_arm_steps_per_s",
            "numpy_fk_arm_steps_per_s",
        ):
            assert row[key] > 0
        assert row["substeps_per_s"] == pytest.approx(4 * row["actions_per_s"])
    dantzig = [s for s in results["servo"] if s["solver"] == "dantzig"]
    assert all(s["max_error_rad"] < 1e-9 for s in dantzig)


def test_bad_arguments_exit_with_usage() -> None:
    with pytest.raises(SystemExit) as exc:
        env_bench.main(["--ns", "17"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        env_bench.main(["--steps", "0"])


def test_dispatcher(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    assert bench.SUBCOMMANDS["env"] == "morph.bench.env"
    assert dispatcher.main(["--help"]) == 0
    assert "env" in capsys.readouterr().out
    assert dispatcher.main(["nonsense"]) == 2
    assert "unknown benchmark 'nonsense'" in capsys.readouterr().err
    monkeypatch.setitem(bench.SUBCOMMANDS, "later", "morph.bench.not_written_yet")
    assert dispatcher.main(["later"]) == 2
    assert "not available yet" in capsys.readouterr().err
