"""Reference learning curve: Stable-Baselines3 SAC on morph's env4 (needs the ``bench`` extra).

    python baselines/sb3_reference.py [TOTAL_STEPS] [SEED]

SB3's SAC with a 256x256 MLP (its defaults otherwise: batch 256, one update per step,
learning_starts 5000 to match morph's), on ``PlanarReacherEnv("env4")``; every 5k steps it prints
the deterministic success rate and mean return over episodes with seeds 0..49, the evaluation of
``python -m morph.train --eval-episodes 50``. It tells whether a learning curve of morph's SAC is
a property of the task or of morph (see docs/learning.md).
"""

from __future__ import annotations

import sys

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback

from morph.envs import PlanarReacherEnv


def evaluate(model: SAC, episodes: int = 50) -> tuple[float, float]:
    """Deterministic success rate and mean return on episode seeds 0 .. episodes-1."""
    env = PlanarReacherEnv("env4")
    wins, returns = 0, []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        done, total, info = False, 0.0, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        wins += bool(info["is_success"])
        returns.append(total)
    env.close()
    return wins / episodes, float(np.mean(returns))


class _Evaluate(BaseCallback):
    def _on_step(self) -> bool:
        if self.num_timesteps % 5000 == 0:
            success, ret = evaluate(self.model)
            print(f"{self.num_timesteps} success={success:.2f} return={ret:.1f}", flush=True)
        return True


def main(argv: list[str]) -> None:
    """Train and print the curve."""
    steps = int(argv[0]) if argv else 40_000
    seed = int(argv[1]) if len(argv) > 1 else 0
    torch.set_num_threads(1)
    model = SAC(
        "MlpPolicy",
        PlanarReacherEnv("env4"),
        policy_kwargs={"net_arch": [256, 256]},
        learning_starts=5000,
        seed=seed,
    )
    model.learn(steps, callback=_Evaluate())


if __name__ == "__main__":
    main(sys.argv[1:])
