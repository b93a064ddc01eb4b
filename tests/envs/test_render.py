"""Tests of morph.render: rollout GIFs from the API and the command line."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from morph.envs.render import FrameInfo, annotate
from morph.render import POLICIES, main, render_rollout, render_tiled


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))


def test_scripted_rollout_gif(tmp_path: Path) -> None:
    out = tmp_path / "sub" / "arm.gif"
    summary = render_rollout("env8", out, "scripted", seed=2, size=48, every=3)
    assert summary.success and summary.steps < 200
    frames = iio.imread(out, index=None)
    assert frames.shape == (summary.frames, 48, 48, 3)
    assert summary.frames == 1 + summary.steps // 3 + (summary.steps % 3 != 0)
    assert not np.array_equal(frames[0], frames[-1])  # the arm moved


def test_a_callable_policy_is_plugged_in(tmp_path: Path) -> None:
    seen: list[np.ndarray] = []

    def still(obs: np.ndarray) -> np.ndarray:
        seen.append(obs)
        return np.zeros(3, dtype=np.float32)

    gif = tmp_path / "still.gif"
    summary = render_rollout("env4", gif, still, steps=7, size=32, every=1, overlay=False)
    assert len(seen) == 7 and seen[0].shape == (13,)
    assert summary.frames == 8 and not summary.success
    frames = iio.imread(tmp_path / "still.gif", index=None)
    np.testing.assert_array_equal(frames[0], frames[-1])  # zero actions: nothing moves


def test_random_policy_is_seeded() -> None:
    a, b = POLICIES["random"](3, 1), POLICIES["random"](3, 1)
    obs = np.zeros(13, dtype=np.float32)
    np.testing.assert_array_equal(a(obs), b(obs))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"out": "arm.png"}, r"\.gif"),
        ({"policy": "greedy"}, "unknown policy 'greedy'.*random, scripted"),
        ({"steps": 0}, "steps"),
        ({"morphology": "env0"}, "unknown preset"),
        ({"fps": 0.0}, "fps"),
    ],
)
def test_bad_arguments(tmp_path: Path, kwargs: dict, match: str) -> None:
    args = {"morphology": "env1", "out": "arm.gif", **kwargs}
    args["out"] = tmp_path / args["out"]
    morphology, out = args.pop("morphology"), args.pop("out")
    with pytest.raises(ValueError, match=match):
        render_rollout(morphology, out, **args)


def test_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli.gif"
    argv = ["--morphology", "env3", "--out", str(out), "--steps", "5", "--size", "32"]
    assert main([*argv, "--policy", "random", "--seed", "4"]) == 0
    assert out.is_file() and "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["--morphology", "env42", "--out", str(out)])
    assert exc.value.code == 2
    assert "unknown preset" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*argv, "--checkpoint", str(tmp_path / "missing.pt")])
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_checkpoint_hook_renders_a_saved_agent(tmp_path: Path) -> None:
    sac = pytest.importorskip("morph.sac")
    from morph.backbones import BackboneSpec
    from morph.checkpoint import save_checkpoint
    from morph.layout import GLOBAL_DIM, TOKEN_DIM
    from morph.render import checkpoint_policy

    agent = sac.SACAgent("gru", BackboneSpec(TOKEN_DIM, GLOBAL_DIM, 4), seed=0)
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"backbone": "gru", "agent": agent.state_dict(), "n_max": 4})
    policy = checkpoint_policy(path, 3)
    action = policy(np.zeros(13, dtype=np.float32))
    assert action.shape == (3,) and np.abs(action).max() <= 0.2 + 1e-6
    summary = render_rollout("env4", tmp_path / "agent.gif", policy, steps=4, size=32)
    assert summary.steps == 4


@pytest.mark.slow
def test_checkpoint_hook_renders_a_policy_file(tmp_path: Path) -> None:
    sac = pytest.importorskip("morph.sac")
    from morph.backbones import BackboneSpec
    from morph.checkpoint import save_checkpoint
    from morph.export import export_policy
    from morph.layout import GLOBAL_DIM, TOKEN_DIM
    from morph.render import checkpoint_policy

    agent = sac.SACAgent("mlp", BackboneSpec(TOKEN_DIM, GLOBAL_DIM, 4), seed=0)
    ckpt = tmp_path / "checkpoint.pt"
    save_checkpoint(ckpt, {"backbone": "mlp", "agent": agent.state_dict(), "n_max": 4})
    policy_file = export_policy(ckpt, tmp_path / "policy.pt")
    obs = np.linspace(-1.0, 1.0, 13, dtype=np.float32)
    from_file = checkpoint_policy(policy_file, 3)(obs)
    from_checkpoint = checkpoint_policy(ckpt, 3)(obs)
    assert from_file.shape == (3,) and np.abs(from_file).max() <= 0.2 + 1e-6
    np.testing.assert_allclose(from_file, from_checkpoint, atol=1e-6)
    out = tmp_path / "policy.gif"
    assert (
        main(
            [
                "--morphology",
                "env4",
                "--out",
                str(out),
                "--steps",
                "3",
                "--size",
                "32",
                "--checkpoint",
                str(policy_file),
            ]
        )
        == 0
    )
    assert out.is_file()


def test_frames_are_annotated_and_the_overlay_can_be_turned_off(tmp_path: Path) -> None:
    plain, marked = tmp_path / "plain.gif", tmp_path / "marked.gif"
    render_rollout("env4", plain, "scripted", steps=6, every=3, size=120, overlay=False)
    render_rollout("env4", marked, "scripted", steps=6, every=3, size=120)
    a, b = iio.imread(plain), iio.imread(marked)  # [T, H, W, 3]
    assert a.shape == b.shape
    differs = np.any(a != b, axis=-1)  # [T, H, W]
    assert differs[:, :30, :40].any(axis=(1, 2)).all()  # the text, top left, on every frame
    assert differs[:, -10:, :60].any(axis=(1, 2)).all()  # the scale bar, bottom left


def test_the_annotation_states_the_frame_and_the_scale() -> None:
    frame = np.full((120, 120, 3), 255, dtype=np.uint8)
    info = FrameInfo(step=7, distance=0.25, hold=3, success=False, label="env4")
    done = FrameInfo(step=7, distance=0.25, hold=50, success=True, label="env4")
    plain, success = annotate(frame, info, 0.01), annotate(frame, done, 0.01)
    assert not np.array_equal(plain, frame)
    green = (success[..., 1] > 100) & (success[..., 0] < 80)  # the "success" line
    assert green.any() and not ((plain[..., 1] > 100) & (plain[..., 0] < 80)).any()
    # 1 cm per pixel, 120 px wide: the longest bar within 30 px is 25 cm = 25 px
    bar = np.where((plain[-6] < 100).all(axis=-1))[0]
    assert bar.min() == 4 and bar.max() - bar.min() == 25


def test_several_morphologies_are_tiled_in_one_gif(tmp_path: Path) -> None:
    out = tmp_path / "tiled.gif"
    summaries = render_tiled(["1-1", "env4"], out, "scripted", steps=8, every=4, size=100)
    frames = iio.imread(out)
    assert frames.shape[1:] == (100, 2 * 100 + 2, 3)
    assert len(frames) == max(s.frames for s in summaries) == summaries[0].frames
    assert [s.steps for s in summaries] == [8, 8]
    argv = ["--morphology", "1-1,env4", "--out", str(tmp_path / "cli.gif"), "--steps", "4"]
    assert main([*argv, "--size", "80", "--no-overlay"]) == 0
    assert iio.imread(tmp_path / "cli.gif").shape[2] == 2 * 80 + 2
