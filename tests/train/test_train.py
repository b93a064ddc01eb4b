"""End-to-end tests of ``python -m morph.train`` and ``python -m morph.evaluate`` (tiny runs)."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from reliability.tiny import TINY, KillAt, Killed, wait_for  # tests/reliability/tiny.py

from morph import evaluate, train
from morph.backbones import BACKBONES
from morph.checkpoint import load_checkpoint
from morph.config import TrainConfig
from morph.run_dir import CHECKPOINT_FILE, CONFIG_FILE, DONE_FILE, EVAL_FILE, METRICS_FILE
from morph.train import cli as train_cli
from morph.train.loop import Trainer


def _train(tmp: Path, *extra: str) -> int:
    return train.main([*TINY, *extra])


def _metric_rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / METRICS_FILE).open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("backbone", sorted(BACKBONES))
def test_train_then_evaluate_every_backbone(tmp_path: Path, backbone: str, capsys) -> None:
    run = tmp_path / backbone
    rc = _train(tmp_path, "--backbone", backbone, "--envs", "1-1,env5", "--eval-envs", "env4",
                "--total-steps", "400", "--run-dir", str(run))  # fmt: skip
    assert rc == 0
    for name in (CONFIG_FILE, METRICS_FILE, EVAL_FILE, CHECKPOINT_FILE, DONE_FILE):
        assert (run / name).exists(), name
    config = json.loads((run / CONFIG_FILE).read_text())
    assert config["backbone"] == backbone
    assert config["param_counts"]["actor"] > 0 and config["param_counts"]["critic"] > 0
    assert config["envs"] == ["1-1", "env5"]
    out = capsys.readouterr().out
    assert "env4" in out and "parameters (full): actor" in out
    metrics = {r["metric"] for r in _metric_rows(run)}
    assert {"success_rate", "mean_return", "critic_loss", "actor_loss", "alpha"} <= metrics
    out_csv = tmp_path / f"{backbone}-eval.csv"
    rc = evaluate.main([str(run), "--envs", "env4,env7", "--episodes", "3", "--out", str(out_csv)])
    assert rc == 0
    with out_csv.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["morphology"] for r in rows] == ["env4", "env7"]
    assert all(int(r["episodes"]) == 3 for r in rows)


def test_evaluation_is_deterministic_and_seeded(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                  "--total-steps", "200", "--run-dir", str(run)) == 0  # fmt: skip
    outs = []
    for i in range(2):
        out = tmp_path / f"e{i}.csv"
        assert (
            evaluate.main([str(run), "--envs", "env4", "--episodes", "4", "--out", str(out)]) == 0
        )
        outs.append(out.read_text())
    assert outs[0] == outs[1]


def test_zero_shot_on_longer_arm_for_sequence_backbones(tmp_path: Path) -> None:
    run = tmp_path / "gru"
    assert _train(tmp_path, "--backbone", "gru", "--envs", "1-1", "--eval-envs", "1-1",
                  "--total-steps", "200", "--run-dir", str(run)) == 0  # fmt: skip
    out = tmp_path / "zs.csv"
    assert evaluate.main([str(run), "--envs", "env1,1-1-1-1-1-1-1-1", "--episodes", "2",
                          "--out", str(out)]) == 0  # fmt: skip
    rows = list(csv.DictReader(out.open()))
    assert [r["morphology"] for r in rows] == ["env1", "1.0-1.0-1.0-1.0-1.0-1.0-1.0-1.0"]
    for row in rows:
        assert int(row["episodes"]) == 2 and math.isfinite(float(row["mean_return"]))
        assert 0.0 <= float(row["success_rate"]) <= 1.0


def test_mlp_rejects_more_links_than_built_for(tmp_path: Path, capsys) -> None:
    run = tmp_path / "mlp"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "1-1", "--eval-envs", "1-1",
                  "--total-steps", "200", "--run-dir", str(run)) == 0  # fmt: skip
    capsys.readouterr()
    assert evaluate.main([str(run), "--envs", "env4", "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert "built for at most 2 links" in err


def test_unknown_backbone_is_a_clear_error(tmp_path: Path, capsys) -> None:
    rc = _train(tmp_path, "--backbone", "lstm", "--total-steps", "100",
                "--run-dir", str(tmp_path / "x"))  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "lstm" in err and "gru" in err and "transformer" in err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--envs", "env10"], "unknown preset"),
        (["--set", "sac.gama=0.9"], "unknown sac field 'gama'"),
        (["--set", "sac.batch_size=1.5"], "sac.batch_size: expected int"),
        (["--set", "gamma=0.9"], "sac.FIELD=VALUE"),
        (["--preset", "huge"], "no preset 'huge'"),
        (["--tag", "novalue"], "KEY=VALUE"),
    ],
)
def test_bad_arguments(tmp_path: Path, capsys, args: list[str], message: str) -> None:
    rc = _train(tmp_path, "--backbone", "mlp", "--total-steps", "100",
                "--run-dir", str(tmp_path / "x"), *args)  # fmt: skip
    assert rc == 2
    assert message in capsys.readouterr().err


def test_checkpoint_of_another_backbone_and_truncated_file(tmp_path: Path, capsys) -> None:
    run = tmp_path / "mlp"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                  "--total-steps", "200", "--run-dir", str(run)) == 0  # fmt: skip
    capsys.readouterr()
    rc = _train(tmp_path, "--backbone", "gru", "--envs", "env4", "--total-steps", "100",
                "--init-from", str(run), "--run-dir", str(tmp_path / "ft"))  # fmt: skip
    assert rc == 2
    err = capsys.readouterr().err
    assert "mlp" in err and "gru" in err
    broken = tmp_path / "broken.pt"
    data = (run / CHECKPOINT_FILE).read_bytes()
    broken.write_bytes(data[: len(data) // 2])
    assert evaluate.main([str(broken), "--envs", "env4", "--episodes", "1"]) == 2
    assert "truncated or corrupt" in capsys.readouterr().err


def test_fine_tune_from_checkpoint(tmp_path: Path) -> None:
    pre = tmp_path / "pre"
    assert _train(tmp_path, "--backbone", "gru", "--envs", "1-1,env1", "--eval-envs", "env4",
                  "--total-steps", "200", "--run-dir", str(pre)) == 0  # fmt: skip
    for mode in ("full", "frozen-trunk", "heads"):
        ft = tmp_path / f"ft-{mode}"
        assert _train(tmp_path, "--backbone", "gru", "--envs", "env4", "--eval-envs", "env4",
                      "--total-steps", "200", "--init-from", str(pre / CHECKPOINT_FILE),
                      "--finetune", mode, "--run-dir", str(ft)) == 0  # fmt: skip
        config = json.loads((ft / CONFIG_FILE).read_text())
        counts = config["param_counts"]
        if mode == "full":
            assert counts["actor_trainable"] == counts["actor"]
        else:  # the trunk is all but the output layer: most of the actor is frozen
            assert counts["actor_trainable"] < 0.5 * counts["actor"]
        assert config["carried"]["finetune"] == mode


def test_fine_tune_carries_alpha_and_warms_up_for_one_batch(tmp_path: Path, capsys) -> None:
    pre = tmp_path / "pre"
    assert _train(tmp_path, "--backbone", "gru", "--envs", "1-1,env1", "--eval-envs", "env4",
                  "--total-steps", "300", "--run-dir", str(pre)) == 0  # fmt: skip
    saved = load_checkpoint(pre / CHECKPOINT_FILE)["agent"]["alpha"]["log_alpha"]
    assert float(saved.mean()) < -0.01  # the pretrained temperature moved away from log 1 = 0
    common = ["--backbone", "gru", "--envs", "env4", "--eval-envs", "env4", "--total-steps",
              "200", "--init-from", str(pre)]  # fmt: skip
    no_warmup = [a for a in TINY if a not in ("sac.learning_starts=64",)]
    no_warmup.remove("--set")  # the flag before "sac.learning_starts=64"
    assert no_warmup[:4] == ["--recipe", "sac", "--preset", "tiny"]
    assert "sac.batch_size=32" in no_warmup
    ft = tmp_path / "ft"
    assert train.main([*no_warmup, *common, "--run-dir", str(ft)]) == 0
    config = json.loads((ft / CONFIG_FILE).read_text())
    assert config["carried"]["log_alpha"] == pytest.approx([float(saved.mean())])
    assert config["sac"]["learning_starts"] == 32  # one batch (TINY's sac.batch_size)
    first = load_checkpoint(ft / CHECKPOINT_FILE)["agent"]
    assert first["num_updates"] == 200 - 32 + 1  # updates from the 32nd arm-step on
    assert "first update after 32 steps" in capsys.readouterr().out

    reset = tmp_path / "reset"
    assert train.main([*no_warmup, *common, "--finetune-reset-alpha", "--run-dir", str(reset)]) == 0
    config = json.loads((reset / CONFIG_FILE).read_text())
    assert config["finetune_reset_alpha"] is True
    assert config["carried"]["log_alpha"].startswith("not carried")
    explicit = tmp_path / "explicit"
    assert train.main([*no_warmup, *common, "--set", "sac.learning_starts=100",
                       "--run-dir", str(explicit)]) == 0  # fmt: skip
    assert json.loads((explicit / CONFIG_FILE).read_text())["sac"]["learning_starts"] == 100


def _eval_at(run_dir: Path, step: int) -> dict[tuple[str, str], float]:
    return {
        (r["morphology"], r["metric"]): float(r["value"])
        for r in _metric_rows(run_dir)
        if r["metric"] in ("success_rate", "mean_return") and int(r["step"]) == step
    }


def test_fine_tune_curve_starts_with_the_zero_shot_point(tmp_path: Path) -> None:
    pre = tmp_path / "pre"
    assert _train(tmp_path, "--backbone", "gru", "--envs", "1-1", "--eval-envs", "env4",
                  "--total-steps", "200", "--run-dir", str(pre)) == 0  # fmt: skip
    ft = tmp_path / "ft"
    assert _train(tmp_path, "--backbone", "gru", "--envs", "env4", "--eval-envs", "env4,1-1",
                  "--total-steps", "200", "--eval-episodes", "3", "--init-from", str(pre),
                  "--run-dir", str(ft)) == 0  # fmt: skip
    assert json.loads((ft / CONFIG_FILE).read_text())["eval_at_start"] is True
    # Step 0 is the checkpoint evaluated as it is: what morph.evaluate gives on the same episodes.
    zero_shot = tmp_path / "zero-shot.csv"
    assert evaluate.main([str(pre / CHECKPOINT_FILE), "--envs", "env4,1-1", "--episodes", "3",
                          "--out", str(zero_shot)]) == 0  # fmt: skip
    with zero_shot.open(newline="") as f:
        expected = {
            (r["morphology"], metric): float(r[metric])
            for r in csv.DictReader(f)
            for metric in ("success_rate", "mean_return")
        }
    assert len(expected) == 4
    assert _eval_at(ft, 0) == pytest.approx(expected, rel=1e-5)


def test_eval_at_start_changes_nothing_else(tmp_path: Path) -> None:
    runs = {}
    for flag in ("--eval-at-start", "--no-eval-at-start"):
        runs[flag] = tmp_path / flag
        assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                      "--total-steps", "300", flag, "--run-dir", str(runs[flag])) == 0  # fmt: skip
    with_start, without = (_metric_rows(runs[f]) for f in ("--eval-at-start", "--no-eval-at-start"))
    step0 = [r for r in with_start if r["step"] == "0"]
    assert {r["metric"] for r in step0} == {"success_rate", "mean_return"}
    assert not [r for r in without if r["step"] == "0"]
    # The training itself (losses, alpha, returns) is the same: the step-0 evaluation draws
    # nothing from the training RNGs.
    strip = [(r["step"], r["morphology"], r["metric"], r["value"])
             for r in with_start if r["step"] != "0" and r["metric"] != "env_steps_per_s"]  # fmt: skip
    assert strip == [(r["step"], r["morphology"], r["metric"], r["value"])
                     for r in without if r["metric"] != "env_steps_per_s"]  # fmt: skip


def test_one_evaluation_per_step_when_the_last_periodic_one_is_due_at_the_end(
    tmp_path: Path,
) -> None:
    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4,1-1",
                  "--total-steps", "400", "--run-dir", str(run)) == 0  # fmt: skip
    keys = [
        (r["step"], r["morphology"]) for r in _metric_rows(run) if r["metric"] == "success_rate"
    ]
    assert sorted(keys) == sorted({(s, m) for s in ("200", "400") for m in ("env4", "1.0-1.0")})


def test_a_finished_run_extended_is_the_longer_run(tmp_path: Path, capsys) -> None:
    common = ["--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4"]
    direct, extended = tmp_path / "direct", tmp_path / "extended"
    assert _train(tmp_path, *common, "--total-steps", "400", "--run-dir", str(direct)) == 0
    assert _train(tmp_path, *common, "--total-steps", "200", "--run-dir", str(extended)) == 0
    assert (extended / DONE_FILE).exists()
    assert _train(tmp_path, "--resume", "--total-steps", "400", "--run-dir", str(extended)) == 0
    assert "extending" in capsys.readouterr().out
    config = json.loads((extended / CONFIG_FILE).read_text())
    assert config["total_steps"] == 400 and config["extended_from"] == [200]
    assert json.loads((extended / DONE_FILE).read_text())["step"] == 400

    def rows(run: Path) -> list[tuple[str, str, str, str]]:
        return [(r["step"], r["morphology"], r["metric"], r["value"])
                for r in _metric_rows(run) if r["metric"] != "env_steps_per_s"]  # fmt: skip

    # Losses, alpha, returns and evaluations: row for row those of the run that was 400 long.
    assert rows(extended) == rows(direct)
    assert _train(tmp_path, "--resume", "--total-steps", "300", "--run-dir", str(extended)) == 2
    assert "extended, not shortened" in capsys.readouterr().err


def test_refuses_to_overwrite_a_run(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    args = ["--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4", "--total-steps", "100",
            "--run-dir", str(run)]  # fmt: skip
    assert _train(tmp_path, *args) == 0
    assert _train(tmp_path, *args) == 2
    assert "--resume" in capsys.readouterr().err


_KILL_ARGS = ["--backbone", "mlp", "--envs", "1-1,env4", "--eval-envs", "env4", "--seed", "3",
              "--total-steps", "1200", "--eval-every", "400", "--checkpoint-every", "400"]  # fmt: skip
"""The run the kill tests interrupt: checkpoints at 400 and 800 of 1,200 steps."""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:data:`_KILL_ARGS` run to the end without interruption."""
    full = tmp_path_factory.mktemp("uninterrupted") / "full"
    assert train.main([*TINY, *_KILL_ARGS, "--run-dir", str(full)]) == 0
    return full


def _start_and_signal(run_dir: Path, sig: signal.Signals) -> subprocess.Popen:
    """Start :data:`_KILL_ARGS` in a subprocess and send it ``sig`` once it has logged rows past its
    first checkpoint (rows the checkpoint does not cover); return the ended process."""
    cmd = [sys.executable, "-m", "morph.train", *TINY, *_KILL_ARGS, "--run-dir", str(run_dir)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with (run_dir.parent / "stderr.txt").open("wb") as err:  # read by the caller
        proc = subprocess.Popen(
            cmd,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
            # SIGINT's default back: a test runner in the background may ignore it
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
    try:
        wait_for(run_dir / CHECKPOINT_FILE, timeout=120)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            rows = _metric_rows(run_dir) if (run_dir / METRICS_FILE).exists() else []
            if any(int(r["step"]) > 400 for r in rows) or proc.poll() is not None:
                break
            time.sleep(0.05)
        proc.send_signal(sig)
    finally:
        proc.wait(timeout=60)
    if (run_dir / DONE_FILE).exists():
        pytest.skip("the run finished before it could be killed (machine too fast)")
    return proc


def _assert_resumes_exactly(killed: Path, full: Path) -> None:
    """``--resume`` of ``killed`` ends as the uninterrupted run ``full``: every metrics row once,
    learning quantities and the final evaluation equal."""
    assert train.main(["--resume", "--run-dir", str(killed), "--no-progress"]) == 0
    assert json.loads((killed / DONE_FILE).read_text())["step"] == 1200
    full_rows = _metric_rows(full)
    killed_rows = _metric_rows(killed)
    key = lambda r: (int(r["step"]), r["morphology"], r["metric"])  # noqa: E731
    assert sorted(map(key, killed_rows)) == sorted(map(key, full_rows))  # none lost or doubled

    def values(rows):
        return {key(r): float(r["value"]) for r in rows if r["metric"] not in ("env_steps_per_s",)}

    a, b = values(full_rows), values(killed_rows)
    for k in a:
        assert a[k] == pytest.approx(b[k], rel=1e-5, abs=1e-6), k
    assert (full / EVAL_FILE).read_text() == (killed / EVAL_FILE).read_text()


@pytest.mark.slow
def test_sigkill_then_resume_continues_exactly(tmp_path: Path, uninterrupted: Path) -> None:
    """A run killed with SIGKILL resumes from its last periodic checkpoint: step counter
    continues, metrics neither lost nor doubled, and the result equals that of an uninterrupted
    run with the same seed."""
    killed = tmp_path / "killed"
    _start_and_signal(killed, signal.SIGKILL)
    step_at_kill = int(load_checkpoint(killed / CHECKPOINT_FILE)["step"])
    assert 0 < step_at_kill < 1200
    _assert_resumes_exactly(killed, uninterrupted)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_checkpoints_the_step_it_arrives_in(
    tmp_path: Path, uninterrupted: Path, sig: signal.Signals
) -> None:
    """SIGTERM (a preemption, ``kill``) or SIGINT (Ctrl-C): the run writes a checkpoint at the step
    it is in, past the periodic one, says so, exits 128 + the signal's number, and resumes
    exactly."""
    stopped = tmp_path / "stopped"
    proc = _start_and_signal(stopped, sig)
    err = (tmp_path / "stderr.txt").read_text()
    assert proc.returncode == 128 + sig, err
    assert f"stopped by {sig.name} at step" in err and "--resume" in err
    step = int(load_checkpoint(stopped / CHECKPOINT_FILE)["step"])
    logged = max(int(r["step"]) for r in _metric_rows(stopped))
    assert 400 < step < 1200 and step >= logged  # no row the checkpoint does not cover
    _assert_resumes_exactly(stopped, uninterrupted)


def test_a_resume_between_sparse_updates_logs_the_latest_update(tmp_path: Path) -> None:
    """With fewer updates than log intervals (one per 250 arm-steps: at 313, 563), the rows at 500
    carry the update of 313, which the checkpoint at 400 must keep for a resume from it."""
    args = [*TINY, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4", "--seed", "1",
            "--updates-per-step", "0.004", "--total-steps", "800"]  # fmt: skip
    full, crashed = tmp_path / "full", tmp_path / "crashed"
    assert train.main([*args, "--run-dir", str(full)]) == 0
    config = train.config_from_args(train.build_parser().parse_args(args))
    with pytest.raises(Killed):  # at the update of 563
        Trainer(config, crashed, progress=False, hooks=KillAt(500)).run()
    assert int(load_checkpoint(crashed / CHECKPOINT_FILE)["step"]) == 400
    assert train.main(["--resume", "--run-dir", str(crashed), "--no-progress"]) == 0

    def losses(run_dir: Path) -> dict[tuple[int, str], float]:
        return {
            (int(r["step"]), r["metric"]): float(r["value"])
            for r in _metric_rows(run_dir)
            if r["metric"] in ("critic_loss", "actor_loss", "alpha")
        }

    expected = losses(full)
    assert (500, "critic_loss") in expected and (300, "critic_loss") not in expected
    assert losses(crashed) == pytest.approx(expected)


def test_resume_of_a_finished_run_is_a_no_op(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                  "--total-steps", "100", "--run-dir", str(run)) == 0  # fmt: skip
    assert train.main(["--resume", "--run-dir", str(run)]) == 0
    assert "already finished" in capsys.readouterr().out


def test_resume_refuses_flags_that_differ_from_the_run(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    argv = [*TINY, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
            "--total-steps", "100", "--tag", "seed=0", "--run-dir", str(run)]  # fmt: skip
    assert train.main(argv) == 0
    capsys.readouterr()
    # The flags it started with (as a sweep resumes a run) pass, and so do the same values
    # written otherwise, or a part of them.
    for flags in (
        [],
        ["--set", "sac.batch_size=32"],
        ["--set", "sac.gamma=.99", "--updates-per-step", "1"],
        ["--tag", "seed=0", "--eval-episodes", "2"],
    ):
        assert train.main([*argv, "--resume", *flags]) == 0, flags
        assert "already finished" in capsys.readouterr().out
        assert train.main(["--resume", "--run-dir", str(run), *flags]) == 0, flags
        assert "already finished" in capsys.readouterr().out
    for flags, named in (
        (["--backbone", "gru"], "backbone='gru' (the run's: 'mlp')"),
        (["--set", "sac.actor_lr=0.5"], "sac.actor_lr=0.5 (the run's: 0.0003)"),
        (["--set", "sac.batch_size=64"], "sac.batch_size=64 (the run's: 32)"),
        (["--updates-per-step", "2"], "sac.updates_per_step=2.0 (the run's: 1"),
        (["--eval-episodes", "9"], "eval_episodes=9 (the run's: 2)"),
        (["--tag", "seed=1"], "tags={'seed': '1'} (the run's: {'seed': '0'})"),
        (["--init-from", str(run)], "(the run started from scratch)"),
        (["--compile"], "sac.compile=True (the run's: False)"),  # 100 steps: not compiled
    ):
        assert train.main(["--resume", "--run-dir", str(run), *flags]) == 2, flags
        err = capsys.readouterr().err
        assert "--resume continues the run as" in err and named in err, (flags, err)
    # A flag's value is checked as for a new run.
    assert train.main(["--resume", "--run-dir", str(run), "--envs", "env99"]) == 2
    assert "env99" in capsys.readouterr().err
    # A run recorded before the compile choice became `derived` (it was an override then)
    # resumes with its own flags: the check passes and the missing checkpoint is what stops it.
    old = tmp_path / "old"
    old.mkdir()
    config = json.loads((run / CONFIG_FILE).read_text())
    config["sac"] = {**config.get("sac", {}), "compile": True}
    config["sac_overrides"] = [*config.get("sac_overrides", []), "compile=true"]
    (old / CONFIG_FILE).write_text(json.dumps(config))
    assert train.main([*argv[:-1], str(old), "--resume", "--compile"]) == 2
    assert "has no checkpoint.pt to resume from" in capsys.readouterr().err


# ---------------------------------------------------------------- --compile auto


def _sac_overrides(*argv: str) -> tuple[str, ...]:
    """What the run applies to SACConfig beyond plain SAC (recipe ``sac``): the user's overrides,
    then the derived ones."""
    args = train.build_parser().parse_args(["--recipe", "sac", *argv])
    return train.config_from_args(args).overrides("sac")


def test_auto_compile_is_a_derived_value_not_a_user_override(with_compiler) -> None:
    config = train.config_from_args(train.build_parser().parse_args(["--backbone", "gru"]))
    assert config.sac_overrides == ()
    assert config.derived == (("sac.compile", "true"), ("sac.fused", "true"))
    assert config.to_json()["derived"] == {"sac.compile": "true", "sac.fused": "true"}
    assert TrainConfig.from_json(config.to_json()) == config  # a resume keeps the decision
    with pytest.raises(ValueError, match="must be sac.FIELD or backbone.FIELD"):
        TrainConfig(derived=(("compile", "true"),))


@pytest.fixture
def with_compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(train_cli, "cxx_compiler", lambda: "/usr/bin/g++")
    monkeypatch.setattr(train_cli.sys, "platform", "linux")


def test_auto_compile_decides_by_backbone_length_and_device(with_compiler) -> None:
    long = str(train.AUTO_COMPILE_MIN_STEPS)
    short = str(train.AUTO_COMPILE_MIN_STEPS - 1)
    assert "compile=true" in _sac_overrides("--backbone", "gru", "--total-steps", long)
    assert "compile=true" in _sac_overrides("--backbone", "gru")  # the default job is long
    assert _sac_overrides("--backbone", "gru", "--total-steps", short) == ()
    assert _sac_overrides("--backbone", "mlp", "--total-steps", long) == ()  # no measured gain
    assert _sac_overrides("--backbone", "gru", "--total-steps", long, "--device", "cuda") == ()
    assert train.auto_compile("no-such-backbone", 10**6, "cpu") is False


def test_auto_compile_takes_the_gnn_only_with_static_shapes(with_compiler) -> None:
    # the default preset runs the dense graph: one compiled graph, the fused step with it
    assert _sac_overrides("--backbone", "gnn") == ("compile=true", "fused=true")
    assert _sac_overrides("--backbone", "gnn", "--set", "backbone.conv=smp") == (
        "compile=true",
        "fused=true",
    )
    # the sparse graph and the "sum" critic select the real links: their shapes depend on the
    # data, so they stay eager unless the run asks for a compile
    sparse = ("--set", "backbone.graph=sparse")
    assert _sac_overrides("--backbone", "gnn", *sparse) == ()
    assert _sac_overrides("--backbone", "gnn", "--preset", "smp") == ()  # SMP's sparse graph
    assert _sac_overrides("--backbone", "gnn", "--set", "backbone.q_aggregate=sum") == ()
    assert _sac_overrides("--backbone", "gnn", *sparse, "--compile") == ("compile=true",)
    # a backbone config that does not resolve is left to the Trainer's error
    assert _sac_overrides("--backbone", "gnn", "--preset", "nosuch") == (
        "compile=true",
        "fused=true",
    )


def test_auto_compile_needs_a_compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(train_cli, "cxx_compiler", lambda: None)
    assert _sac_overrides("--backbone", "gru") == ()


def test_explicit_compile_choices_win(with_compiler, capsys) -> None:
    assert _sac_overrides("--backbone", "gru", "--no-compile") == ("compile=false",)
    assert _sac_overrides("--backbone", "mlp", "--compile") == ("compile=true",)
    assert _sac_overrides("--backbone", "gru", "--set", "sac.compile=false") == ("compile=false",)
    # the fused step comes with an automatic compile, unless the run says otherwise
    assert _sac_overrides("--backbone", "gru") == ("compile=true", "fused=true")
    assert _sac_overrides("--backbone", "gru", "--set", "sac.fused=false") == (
        "fused=false",
        "compile=true",
    )
    renorm = (  # critics with buffers: no fused step
        *("--set", "backbone.critic_batch_renorm=true"),
        *("--set", "backbone.critic_layer_norm=false"),
    )
    assert _sac_overrides("--backbone", "gru", *renorm) == ("compile=true",)
    assert _sac_overrides("--backbone", "gru", "--set", "backbone.critic_batch_renorm=false") == (
        "compile=true",
        "fused=true",
    )  # (the resolved config decides, not the text of the override)
    with pytest.raises(ValueError, match="give one of them"):
        _sac_overrides("--backbone", "gru", "--compile", "--set", "sac.compile=true")


def test_cxx_compiler_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    fake = tmp_path / "my-cxx"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CXX", str(fake))
    assert train.cxx_compiler() == str(fake)
    monkeypatch.setenv("CXX", str(tmp_path / "missing"))
    assert train.cxx_compiler() is None


def test_a_resumed_run_keeps_its_compile_decision(
    tmp_path: Path, with_compiler, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """The auto decision is written into config.json as a derived value, which --resume rebuilds
    from: a run extended past a changed threshold still compiles."""
    monkeypatch.setattr(torch, "compile", lambda fn, **_: fn)  # the decision, not inductor
    monkeypatch.setattr(train_cli, "AUTO_COMPILE_MIN_STEPS", 200)
    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "gru", "--total-steps", "200", "--run-dir", str(run)) == 0
    saved = json.loads((run / CONFIG_FILE).read_text())
    assert saved["derived"] == {"sac.compile": "true", "sac.fused": "true"}
    assert not any("compile" in o for o in saved["sac_overrides"])
    assert "update is compiled" in capsys.readouterr().out
    monkeypatch.setattr(train_cli, "AUTO_COMPILE_MIN_STEPS", 10**9)
    assert _train(tmp_path, "--resume", "--total-steps", "300", "--run-dir", str(run)) == 0
    assert "update is compiled" in capsys.readouterr().out


def test_a_run_resumes_with_its_networks_after_its_preset_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """A preset that changes between versions (the gnn's default went dense) does not strand
    the runs begun before: --resume rebuilds the networks the checkpoint holds."""
    import dataclasses

    from morph.backbones.gnn import GNNBackbone

    run = tmp_path / "run"
    args = ["--backbone", "gnn", "--envs", "env4", "--eval-envs", "env4", "--run-dir", str(run)]
    assert _train(tmp_path, *args, "--total-steps", "200") == 0
    tiny = GNNBackbone.presets["tiny"]
    assert tiny.graph == "sparse"
    changed = {**GNNBackbone.presets, "tiny": dataclasses.replace(tiny, graph="dense")}
    monkeypatch.setattr(GNNBackbone, "presets", changed)  # (the smp layer: other parameters)
    capsys.readouterr()
    assert _train(tmp_path, "--resume", "--total-steps", "300", "--run-dir", str(run)) == 0
    out = capsys.readouterr().out
    assert "resuming with the networks the run was built with (graph=sparse" in out
    ckpt = load_checkpoint(run / CHECKPOINT_FILE)
    assert ckpt["step"] == 300 and ckpt["agent"]["backbone_config"]["graph"] == "sparse"
    saved = json.loads((run / CONFIG_FILE).read_text())  # what the run was started with
    assert not any(k.startswith("backbone.") for k in saved.get("derived") or {})


@pytest.mark.parametrize("n_step", [1, 3])
def test_hindsight_relabels_into_the_buffer_and_resumes_exactly(
    tmp_path: Path, n_step: int
) -> None:
    common = ["--backbone", "mlp", "--envs", "1-1,env4", "--eval-envs", "env4", "--eval-every",
              "300", "--set", "sac.her_future_k=2", "--set", f"sac.n_step={n_step}"]  # fmt: skip
    direct, extended = tmp_path / "direct", tmp_path / "extended"
    # K = 4 arms: their first episodes end (200 steps) at arm-step 800
    assert _train(tmp_path, *common, "--total-steps", "1200", "--run-dir", str(direct)) == 0
    buffer = load_checkpoint(direct / CHECKPOINT_FILE)["buffer"]
    assert int(buffer["total_added"]) > 1200 + 800  # the real and the relabelled transitions
    if n_step > 1:  # n-step transitions (gamma^3) beside the relabelled one-step ones (gamma)
        discounts = buffer["storage"]["discount"]
        assert torch.isclose(discounts, torch.tensor(0.99**3)).any()
        assert torch.isclose(discounts, torch.tensor(0.99)).any()
    # stopped at 600, mid-episode: the records in progress travel in the checkpoint
    assert _train(tmp_path, *common, "--total-steps", "600", "--run-dir", str(extended)) == 0
    assert (
        _train(tmp_path, *common, "--resume", "--total-steps", "1200", "--run-dir", str(extended))
        == 0
    )

    def rows(run: Path) -> list[tuple[str, str, str, str]]:
        return [(r["step"], r["morphology"], r["metric"], r["value"])
                for r in _metric_rows(run) if r["metric"] != "env_steps_per_s"]  # fmt: skip

    assert rows(extended) == rows(direct)


def test_max_wall_time_stops_early_and_still_evaluates(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                  "--total-steps", "10000000", "--max-wall-time", "1",
                  "--run-dir", str(run)) == 0  # fmt: skip
    done = json.loads((run / DONE_FILE).read_text())
    assert done["stopped_by"] == "max_wall_time"
    assert 0 < done["step"] < 10_000_000 and done["wall_time"] >= 1
    assert (run / EVAL_FILE).exists()
    assert _train(tmp_path, "--max-wall-time", "-1", "--run-dir", str(tmp_path / "bad")) == 2


def test_crossq_run_trains_and_is_not_auto_compiled(tmp_path: Path, with_compiler) -> None:
    run = tmp_path / "run"
    args = ["--backbone", "gru", "--envs", "env4", "--eval-envs", "env4", "--total-steps", "300",
            "--set", "sac.critic_mode=crossq", "--set", "backbone.critic_layer_norm=false",
            "--set", "backbone.critic_batch_renorm=true", "--run-dir", str(run)]  # fmt: skip
    config = train.config_from_args(
        train.build_parser().parse_args([*args, "--total-steps", "50000"])
    )
    assert not any(o.startswith("compile=") for o in config.sac_overrides)
    assert _train(tmp_path, *args) == 0
    saved = json.loads((run / CONFIG_FILE).read_text())
    assert saved["sac"]["critic_mode"] == "crossq"
    assert saved["backbone_config"]["critic_batch_renorm"] is True


def test_tensorboard_holds_every_metrics_row_once_also_after_a_resume(
    tmp_path: Path, tensorboard_scalars
) -> None:
    """The event files in RUN_DIR/tb hold exactly the rows of metrics.csv, tag MORPHOLOGY/METRIC,
    also when the run was resumed (here: a finished run extended)."""
    run = tmp_path / "run"
    common = ["--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4", "--run-dir", str(run)]
    assert _train(tmp_path, *common, "--total-steps", "200") == 0
    assert train.main(["--resume", "--run-dir", str(run), "--total-steps", "400",
                       "--no-progress"]) == 0  # fmt: skip
    from_csv = sorted(
        (f"{r['morphology']}/{r['metric']}", int(r["step"]), float(r["value"]))
        for r in _metric_rows(run)
    )
    from_tb = sorted(
        (tag, step, value)
        for tag, points in tensorboard_scalars(run / "tb").items()
        for step, value in points
    )
    assert {"env4/success_rate", "all/critic_loss", "env4/train_return"} <= {t for t, *_ in from_tb}
    assert [(t, s) for t, s, _ in from_tb] == [(t, s) for t, s, _ in from_csv]
    assert [v for *_, v in from_tb] == pytest.approx([v for *_, v in from_csv], rel=1e-5)


def test_no_tensorboard_and_a_missing_wandb(tmp_path: Path, capsys, monkeypatch) -> None:
    import importlib.util

    run = tmp_path / "run"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--eval-envs", "env4",
                  "--total-steps", "100", "--no-tensorboard", "--run-dir", str(run)) == 0  # fmt: skip
    assert (run / METRICS_FILE).exists() and not (run / "tb").exists()
    assert json.loads((run / CONFIG_FILE).read_text())["tensorboard"] is False
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *args: None if name == "wandb" else real(name)
    )
    other = tmp_path / "other"
    assert _train(tmp_path, "--backbone", "mlp", "--envs", "env4", "--wandb",
                  "--run-dir", str(other)) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert err == (
        "morph.train: error: --wandb needs the wandb package, which is not installed "
        "(pip install wandb)"
    )
    assert not other.exists()  # nothing written
