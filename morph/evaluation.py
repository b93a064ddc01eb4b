"""Deterministic evaluation of an agent on fixed morphologies, with the paper's seeding.

Episode ``e`` of a morphology is the env reset with seed ``seed0 + e`` (the paper tests on 200
seeds: ``e = 0 ... 199``), so two agents are compared on exactly the same initial angles, goals
and noise. Episodes run in batches of up to ``num_envs`` arms in one vector env; each arm plays one
episode per batch and its auto-reset is ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import binomtest

from morph.envs import MultiMorphologyVectorEnv, ScriptedReacher
from morph.layout import TOKEN_DIM, VecObs
from morph.morphology import THETA_MAX, Morphology

Policy = Callable[[VecObs], np.ndarray]
"""``VecObs -> unit actions [K, N_max]`` in ``[-1, 1]``."""


@dataclass(frozen=True)
class EvalResult:
    """Evaluation of one morphology.

    Attributes:
        morphology: preset name or spec string.
        episodes: number of episodes.
        success_rate: fraction of episodes that ended in success.
        success_ci_low: lower end of the 95 % Wilson interval of the success rate.
        success_ci_high: upper end of that interval.
        mean_return: mean undiscounted episode return.
        mean_steps_to_success: mean episode length of the successful episodes (NaN if none).
    """

    morphology: str
    episodes: int
    success_rate: float
    success_ci_low: float
    success_ci_high: float
    mean_return: float
    mean_steps_to_success: float

    def as_row(self) -> dict[str, float | int | str]:
        """The row of ``eval.csv``."""
        return asdict(self)


def evaluate_policy(
    policy: Policy,
    morphologies: Sequence[Morphology],
    episodes: int,
    n_max: int,
    *,
    num_envs: int = 50,
    seed0: int = 0,
) -> list[EvalResult]:
    """Run ``episodes`` deterministic episodes per morphology (seeds ``seed0 ... seed0+E-1``)."""
    if episodes <= 0:
        raise ValueError(f"episodes must be positive; got {episodes}")
    results = []
    for morphology in morphologies:
        returns: list[float] = []
        successes: list[bool] = []
        lengths: list[int] = []
        for start in range(0, episodes, num_envs):
            k = min(num_envs, episodes - start)
            env = MultiMorphologyVectorEnv([morphology] * k, n_max=n_max)
            try:
                ret, succ, length = _play_batch(env, policy, seed=seed0 + start)
            finally:
                env.close()
            returns.extend(ret)
            successes.extend(succ)
            lengths.extend(length)
        results.append(_summarise(morphology.label, returns, successes, lengths))
    return results


def _play_batch(
    env: MultiMorphologyVectorEnv, policy: Policy, seed: int
) -> tuple[list[float], list[bool], list[int]]:
    """One episode per arm; arm k is reset with ``seed + k``."""
    k, scale = env.num_envs, env.data_spec.action_scale
    obs = env.reset(episode_seeds=[seed + i for i in range(k)])
    returns = np.zeros(k, dtype=np.float64)
    lengths = np.zeros(k, dtype=np.int64)
    success = np.zeros(k, dtype=bool)
    running = np.ones(k, dtype=bool)
    while running.any():
        actions = policy(obs) * scale  # [K, N_max] radians
        obs, reward, terminated, truncated, infos = env.step(actions)
        returns += np.where(running, reward, 0.0)
        lengths += running
        done = running & (terminated | truncated)
        success |= done & np.asarray(infos["is_success"], dtype=bool)
        running &= ~done
    return returns.tolist(), success.tolist(), lengths.tolist()


def _summarise(
    label: str, returns: list[float], successes: list[bool], lengths: list[int]
) -> EvalResult:
    n = len(successes)
    wins = int(sum(successes))
    ci = binomtest(wins, n).proportion_ci(confidence_level=0.95, method="wilson")
    win_lengths = [ln for ln, s in zip(lengths, successes, strict=True) if s]
    return EvalResult(
        morphology=label,
        episodes=n,
        success_rate=wins / n,
        success_ci_low=float(ci.low),
        success_ci_high=float(ci.high),
        mean_return=float(np.mean(returns)),
        mean_steps_to_success=float(np.mean(win_lengths)) if win_lengths else float("nan"),
    )


def format_table(results: Sequence[EvalResult]) -> str:
    """A plain-text table of evaluation results."""
    head = f"{'morphology':<28} {'episodes':>8} {'success':>8} {'95% CI':>15} {'return':>9} {'steps':>7}"
    lines = [head, "-" * len(head)]
    for r in results:
        ci = f"[{r.success_ci_low:.2f}, {r.success_ci_high:.2f}]"
        steps = "-" if np.isnan(r.mean_steps_to_success) else f"{r.mean_steps_to_success:.1f}"
        lines.append(
            f"{r.morphology:<28} {r.episodes:>8d} {r.success_rate:>8.1%} {ci:>15} "
            f"{r.mean_return:>9.1f} {steps:>7}"
        )
    return "\n".join(lines)


def format_markdown(results: Sequence[EvalResult], command: str) -> str:
    """A Markdown table of evaluation results (success in %), ending with the command that made it."""
    lines = [
        "| morphology | episodes | success | 95 % Wilson interval | mean return | steps to success |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        steps = "–" if np.isnan(r.mean_steps_to_success) else f"{r.mean_steps_to_success:.1f}"
        lines.append(
            f"| `{r.morphology}` | {r.episodes} | {100 * r.success_rate:.1f} % | "
            f"[{100 * r.success_ci_low:.1f}, {100 * r.success_ci_high:.1f}] | "
            f"{r.mean_return:.1f} | {steps} |"
        )
    return "\n".join([*lines, "", f"Command: `{command}`", ""])


def scripted_policy(obs: VecObs) -> np.ndarray:
    """The scripted controller (:class:`morph.envs.ScriptedReacher`) on padded observations, as
    unit actions ``[K, N_max]``: a reference policy that needs no training."""
    out = np.zeros(obs.mask.shape, dtype=np.float32)  # [K, N_max]
    for k in range(obs.mask.shape[0]):
        n = int(obs.mask[k].sum())
        flat = np.concatenate([obs.tokens[k, :n].reshape(TOKEN_DIM * n), obs.globals[k]])
        out[k, :n] = ScriptedReacher(n)(flat) / THETA_MAX
    return out
