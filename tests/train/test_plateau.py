"""``--stop-at-success``: the rule, its checkpointed count, and runs it stops (tiny runs)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from reliability.tiny import TINY_RUN, KillAt, Killed

from morph import train
from morph.evaluation import EvalResult
from morph.morphology import parse_env_list
from morph.run_dir import DONE_FILE, EVAL_FILE, METRICS_FILE
from morph.train import loop
from morph.train.plateau import PlateauRule, PlateauState, training_arms_evaluated


def _result(arm: str, success: float) -> EvalResult:
    return EvalResult(arm, 50, success, 0.0, 1.0, 0.0, float("nan"))


def _arms(text: str):  # a list of arms or one sampler, as --envs gives them
    parsed = parse_env_list(text.split(","))
    return tuple(parsed) if isinstance(parsed, list) else parsed


# ------------------------------------------------------------------ the rule


def test_watched_arms_are_the_training_arms_among_the_evaluation_arms() -> None:
    evals = _arms("1-1,env1,env4")
    assert training_arms_evaluated(_arms("1-1,env1"), evals) == ("1.0-1.0", "env1")  # labels
    assert training_arms_evaluated(_arms("choice:env1/env4"), evals) == ("env1", "env4")
    with pytest.raises(ValueError, match="random sampler"):
        training_arms_evaluated(_arms("random"), evals)
    with pytest.raises(ValueError, match="at least one training arm among --eval-envs"):
        training_arms_evaluated(_arms("env2"), evals)


def test_the_streak_counts_evaluations_in_a_row_with_every_watched_arm_at_the_threshold() -> None:
    rule = PlateauRule(0.9, 2, ("1.0-1.0", "env1"))
    zero_shot_low = [_result("1.0-1.0", 0.95), _result("env1", 0.9), _result("env4", 0.0)]
    one_arm_low = [_result("1.0-1.0", 0.95), _result("env1", 0.88), _result("env4", 1.0)]
    assert rule.streak_after(0, zero_shot_low) == 1  # a held-out arm does not count
    assert rule.streak_after(1, zero_shot_low) == 2 and rule.reached(2)
    assert rule.streak_after(1, one_arm_low) == 0 and not rule.reached(1)
    with pytest.raises(ValueError, match=r"no result for training arm\(s\) \['env1'\]"):
        rule.streak_after(0, [_result("1.0-1.0", 1.0)])


@pytest.mark.parametrize(
    ("threshold", "patience", "match"),
    [(0.0, 3, "stop_at_success"), (1.5, 3, "stop_at_success"), (0.9, 0, "stop_patience")],
)
def test_a_rule_refuses_nonsense(threshold: float, patience: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlateauRule(threshold, patience, ("env4",))


def test_the_checkpointed_state_resumes_or_restarts_its_count() -> None:
    assert PlateauState.from_saved(None, 1000) == PlateauState()  # before the rule existed
    assert PlateauState.from_saved({"streak": 2, "stopped_budget": None}, 1000).streak == 2
    ended = PlateauState.from_saved({"streak": 3, "stopped_budget": 1000}, 1000)
    assert ended.stopped and ended.streak == 3  # killed before done.json: still ended
    assert PlateauState.from_saved({"streak": 3, "stopped_budget": 1000}, 5000) == PlateauState()


# ------------------------------------------------------------------ runs


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--stop-at-success", "1.5"], "stop_at_success must be a success rate in [0, 1]"),
        (["--stop-at-success", "-0.1"], "stop_at_success must be a success rate in [0, 1]"),
        (["--stop-at-success", "0.9", "--stop-patience", "0"], "stop_patience must be"),
        (["--stop-at-success", "0.9", "--eval-every", "0"], "set --eval-every"),
        (["--stop-at-success", "0.9", "--eval-envs", "env7"], "training arm among --eval-envs"),
    ],
)
def test_bad_stop_flags_are_refused_with_the_field_named(
    tmp_path: Path, capsys, flags: list[str], message: str
) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, "--total-steps", "400", *flags, "--run-dir", str(run)]) == 2
    assert message in capsys.readouterr().err
    assert not (run / "config.json").exists()


@pytest.fixture
def solved_from_200(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Evaluations that read 100 % on every arm from step ``solved["from"]`` (200) on and 0 %
    before; the policy still runs (one episode per arm), so the run is otherwise the real one."""
    real, original = loop.evaluate_policy, loop.Trainer._evaluate
    now = {"step": 0}
    solved = {"from": 200}

    def tracking(self, writer, episodes):  # type: ignore[no-untyped-def]
        now["step"] = self.step
        return original(self, writer, episodes)

    def fake(policy, arms, episodes, n_max):  # type: ignore[no-untyped-def]
        success = 1.0 if now["step"] >= solved["from"] else 0.0
        return [_result(r.morphology, success) for r in real(policy, arms, 1, n_max)]

    monkeypatch.setattr(loop.Trainer, "_evaluate", tracking)
    monkeypatch.setattr(loop, "evaluate_policy", fake)
    return solved


def _done(run: Path) -> dict:
    return json.loads((run / DONE_FILE).read_text())


def _eval_steps(run: Path) -> list[int]:
    with (run / METRICS_FILE).open(newline="") as f:
        return [int(r["step"]) for r in csv.DictReader(f) if r["metric"] == "success_rate"]


STOP = ["--stop-at-success", "0.9", "--stop-patience", "3", "--eval-every", "100",
        "--checkpoint-every", "100", "--log-every", "100"]  # fmt: skip


def test_a_run_stops_after_patience_qualifying_evaluations(
    tmp_path: Path, solved_from_200, capsys
) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, *STOP, "--total-steps", "2000", "--run-dir", str(run)]) == 0
    done = _done(run)
    # qualifying evaluations at 200, 300 and 400: the third ends the run there
    assert done["stopped_by"] == "plateau" and done["step"] == 400
    assert _eval_steps(run) == [100, 200, 300, 400]  # the final evaluation has the last step
    assert (run / EVAL_FILE).exists()
    config = json.loads((run / "config.json").read_text())
    assert config["stop_at_success"] == 0.9 and config["stop_patience"] == 3
    assert "stops once env4 read >= 0.9 in 3 evaluations in a row" in capsys.readouterr().out


def test_without_the_rule_the_same_run_goes_to_its_budget(tmp_path: Path, solved_from_200) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, "--eval-every", "100", "--total-steps", "600",
                       "--run-dir", str(run)]) == 0  # fmt: skip
    assert _done(run)["stopped_by"] == "total_steps" and _done(run)["step"] == 600


@pytest.mark.parametrize(
    ("checkpoint_every", "kill_at"),
    [(100, 350), (250, 280)],  # resumed at 300 (an evaluation's step, count 2); at 250 (count 1)
)
def test_a_run_killed_mid_streak_resumes_its_count(
    tmp_path: Path, solved_from_200, checkpoint_every: int, kill_at: int
) -> None:
    direct, killed = tmp_path / "direct", tmp_path / "killed"
    args = [*TINY_RUN, *STOP, "--checkpoint-every", str(checkpoint_every), "--total-steps", "2000"]
    assert train.main([*args, "--run-dir", str(direct)]) == 0
    config = train.config_from_args(train.build_parser().parse_args(args))
    with pytest.raises(Killed):  # a count lost at the resume would end the run later than 400
        loop.Trainer(config, killed, progress=False, hooks=KillAt(kill_at)).run()
    assert not (killed / DONE_FILE).exists()
    assert train.main(["--resume", "--run-dir", str(killed), "--no-progress"]) == 0
    assert _done(killed)["stopped_by"] == "plateau"
    assert _done(killed)["step"] == _done(direct)["step"] == 400
    assert _eval_steps(killed) == _eval_steps(direct)


def test_the_evaluation_at_the_start_does_not_count(tmp_path: Path, solved_from_200) -> None:
    solved_from_200["from"] = 0  # every evaluation reads 100 %, the one at step 0 too
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, *STOP, "--eval-at-start", "--total-steps", "2000",
                       "--run-dir", str(run)]) == 0  # fmt: skip
    assert _done(run)["step"] == 300  # 100, 200, 300: the start (0) is not a periodic evaluation


def test_a_rule_that_cannot_fire_is_warned_about(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, *STOP, "--total-steps", "300", "--run-dir", str(run)]) == 0
    err = capsys.readouterr().err
    assert "--stop-at-success can never stop this run: it makes 2 periodic evaluation(s)" in err
    assert "--stop-at-success can never stop" in "".join(_done(run)["warnings"])


def test_a_run_killed_after_the_rule_ended_it_goes_straight_to_its_final_evaluation(
    tmp_path: Path, solved_from_200
) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, *STOP, "--total-steps", "2000", "--run-dir", str(run)]) == 0
    (run / DONE_FILE).unlink()  # as if killed between the last checkpoint and done.json
    assert train.main(["--resume", "--run-dir", str(run), "--no-progress"]) == 0
    assert _done(run)["stopped_by"] == "plateau" and _done(run)["step"] == 400
    with (run / METRICS_FILE).open(newline="") as f:
        assert max(int(r["step"]) for r in csv.DictReader(f)) == 400  # no training after 400
    # (the final evaluation's rows at 400 are there twice, as for any run killed in that window)


def test_an_extended_plateaued_run_trains_on_and_counts_again(
    tmp_path: Path, solved_from_200
) -> None:
    run = tmp_path / "run"
    assert train.main([*TINY_RUN, *STOP, "--total-steps", "2000", "--run-dir", str(run)]) == 0
    assert train.main(["--resume", "--total-steps", "4000", "--run-dir", str(run),
                       "--no-progress"]) == 0  # fmt: skip
    # a new count: qualifying evaluations at 500, 600 and 700
    assert _done(run)["stopped_by"] == "plateau" and _done(run)["step"] == 700
