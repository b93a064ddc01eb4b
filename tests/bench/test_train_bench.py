"""``python -m morph.bench train`` end to end (tiny runs) and the update's section timer.

No timing is asserted here; the figures are in ``docs/benchmarks.md``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from sac.helpers import SPEC, LinkMLPBackbone, make_batch  # tests/sac/helpers.py

from morph.bench import __main__ as dispatcher
from morph.bench import train as train_bench
from morph.bench.timing import SectionTimer
from morph.hooks import AGENT_SECTIONS, NULL_TIMER
from morph.sac import SACAgent, SACConfig

MIXED = [1, 2, 4, 3, 2, 4, 1, 3]


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_section_labels_cost_nothing_unless_a_timer_is_set():
    agent = SACAgent(LinkMLPBackbone, SPEC, seed=0)
    assert agent.timer is NULL_TIMER
    assert NULL_TIMER.section("critic") is NULL_TIMER.section("actor")  # one shared no-op
    timer = agent.timer = SectionTimer()
    agent.update(make_batch(MIXED, seed=0))
    assert set(timer.seconds) == set(AGENT_SECTIONS) - {"fused step"}
    assert all(v > 0 for v in timer.seconds.values())
    assert all(n == 1 for n in timer.calls.values())
    timer.reset()
    assert not timer.seconds
    # the fused step times as one section (its temperature and target update inside it)
    fused = SACAgent(LinkMLPBackbone, SPEC, config=SACConfig(fused=True), seed=0)
    fused.timer = timer
    fused.update(make_batch(MIXED, seed=0))
    assert set(timer.seconds) == {"fused step"} and timer.calls["fused step"] == 1


# ---------------------------------------------------------------- the benchmark CLI


def test_tiny_train_benchmark(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "train.json"
    argv = ["train", "--steps", "290", "--learning-starts", "256", "--repeats", "1"]
    argv += ["--backbones", "mlp", "--arms", "2", "--json", str(out)]
    if not train_bench.sb3_available():
        argv.append("--no-sb3")
    assert dispatcher.main(argv) == 0
    printed = capsys.readouterr().out
    assert "env steps/s" in printed and "floor" in printed and "load average" in printed
    assert "GEMM floor of one eager update" in printed
    result = json.loads(out.read_text())
    assert result["machine"]["cpu_count"] >= 1 and result["machine"]["git_commit"]
    rows = {r["case"]: r for r in result["throughput"]["rows"]}
    expected = {"morph mlp K=1", "morph mlp K=2"} | (
        {"sb3 mlp"} if train_bench.sb3_available() else set()
    )
    assert set(rows) == expected
    for name in ("morph mlp K=1", "morph mlp K=2"):
        row = rows[name]
        assert row["steps_per_s"] > 0 and row["floor_ms"]["total"] > 0
        gemm = row["gemm_floor_ms"]
        assert gemm["calls"] > 0 and 0 < gemm["best"] <= min(gemm["float32"], gemm["bfloat16"])
        parts = row["ms_per_step"]
        assert set(parts) >= {*train_bench.LOOP_SECTIONS, *train_bench.UPDATE_SECTIONS}
        assert all(parts[k] > 0 for k in ("env", "buffer sample", "critic", "actor"))
        # The window opens after the first update (at arm-step 256): steps 257..290, each with
        # one update per arm-step, for K = 1 and K = 2 alike.
        assert row["timed_steps"] == 34
    if train_bench.sb3_available():
        assert rows["sb3 mlp"]["timed_steps"] == 33 and rows["sb3 mlp"]["ratio_to_sb3"] == 1.0
        assert rows["morph mlp K=1"]["ratio_to_sb3"] > 0
        assert "3x SB3" in printed


def test_tiny_scaling_and_memory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scaling.json"
    argv = ["--no-throughput", "--no-sb3", "--backbones", "mlp", "--repeats", "1"]
    argv += ["--scaling", "--scaling-steps", "3", "--scaling-learning-starts", "256"]
    argv += ["--memory", "--memory-steps", "2", "--json", str(out)]
    assert train_bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert "by link count" in printed and "peak RSS" in printed
    result = json.loads(out.read_text())
    assert set(result["scaling"]["links"]["mlp"]) == {str(n) for n in train_bench.SCALING_LINKS}
    assert set(result["scaling"]["mix"]["mlp"]) == {"1", "2", "4"}
    memory = result["memory"]
    assert memory["bytes_per_transition"] == 37 * memory["n_max"] + 22
    peaks = memory["peak_rss_mb"]
    assert peaks["end of run + checkpoint"] >= peaks["buffer filled"] >= peaks["trainer built"] > 0


def test_bad_arguments_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (
        ["--steps", "100", "--learning-starts", "300"],
        ["--learning-starts", "10"],
        ["--backbones", "lstm"],
        ["--arms", "0"],
    ):
        with pytest.raises(SystemExit):
            train_bench.main(argv)
    assert "must" in capsys.readouterr().err


def test_morph_rows_run_plain_sac_whatever_the_default_recipe() -> None:
    from morph.bench.train.cases import Case, morph_train_config
    from morph.config import apply_overrides
    from morph.sac import SACConfig

    config = morph_train_config(Case("gru", arms=4), 100, 50, 0, "cpu")
    assert config.recipe == "sac" and config.num_envs == 4
    sac = apply_overrides(SACConfig(), config.overrides("sac"), "sac")
    assert (sac.her_future_k, sac.updates_per_step, sac.n_step) == (0, 1.0, 1)  # SB3's work
