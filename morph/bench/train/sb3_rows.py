"""The Stable-Baselines3 row: SB3's SAC on the same env, network and schedule as morph's rows.

Kept apart so that stable-baselines3 stays optional: it is imported only when the row runs
(:func:`sb3_available` says whether it can), and its timed window is placed to match that of the
morph rows (after the first update).
"""

from __future__ import annotations

import time

from morph.bench.train.cases import BATCH_SIZE, BENCH_ENV, SB3_NET


def sb3_available() -> bool:
    """Whether ``stable_baselines3`` can be imported."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def run_sb3(steps: int, learning_starts: int, seed: int, device: str) -> dict:
    """Train SB3 SAC on :data:`BENCH_ENV` with morph's ``mlp`` network; env steps/s after warm-up.

    SB3 trains after an env step once ``num_timesteps > learning_starts``. As for morph, the
    window opens after the first update: at the callback of step ``learning_starts + 2``, just
    before the second update (the env step before it is left out), and closes when ``learn``
    returns.
    """
    import gymnasium
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    import morph.envs

    class Window(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0: float | None = None

        def _on_step(self) -> bool:
            if self.num_timesteps == learning_starts + 2:
                self.t0 = time.perf_counter()
            return True

    env = gymnasium.make(morph.envs.ENV_ID, morphology=BENCH_ENV)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=steps,
        learning_starts=learning_starts,
        batch_size=BATCH_SIZE,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto",
        policy_kwargs={"net_arch": list(SB3_NET)},
        seed=seed,
        device=device,
        verbose=0,
    )
    window = Window()
    start = time.perf_counter()
    model.learn(total_timesteps=steps, callback=window, progress_bar=False)
    end = time.perf_counter()
    env.close()
    if window.t0 is None:
        raise ValueError(f"--steps ({steps}) must exceed --learning-starts ({learning_starts}) + 2")
    timed_steps = steps - learning_starts - 1  # updates 2 .. steps - learning_starts
    return {
        "case": "sb3 mlp",
        "steps_per_s": timed_steps / (end - window.t0),
        "timed_steps": timed_steps,
        "updates": int(model._n_updates),
        "run_s": end - start,
    }
