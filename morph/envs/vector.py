"""``MultiMorphologyVectorEnv``: K arms of possibly different morphologies, stepped together.

The data layout (padded link tokens, mask, globals, auto-reset with ``infos["final_obs"]``) is
the contract of :mod:`morph.layout`. Each arm runs the same task code as
:class:`morph.envs.PlanarReacherEnv` (:class:`morph.envs.task.ReachEpisode`).

Seeding (:mod:`morph.seeding`): ``reset(seed=s)`` gives arm ``k`` its own task stream,
``morph.seeding.generator(s, TASK, k)``, and (with a sampler) its own morphology stream,
``generator(s, MORPHOLOGY, k)``; each arm keeps drawing from them across its auto-resets, as a
single env does across ``reset()`` calls without a seed. So arm ``k`` matches a
:class:`morph.envs.PlanarReacherEnv` whose ``np_random`` is that task generator, step for step, and
no arm of one seed replays an arm of another. ``reset(episode_seeds=[e_0, ...])`` instead starts
arm ``k`` exactly like ``PlanarReacherEnv.reset(seed=e_k)``: the evaluation's fixed episodes.

Physics layout: ``"per_arm"`` gives every arm its own PyBullet client; ``"shared"`` loads all arms
into one client, :data:`ARM_SPACING` apart, and advances them with one ``stepSimulation`` call
(their collision filters are cleared, so they never touch, and each arm stays its own simulation
island, so the solver works arm by arm). Both give the same trajectories, bit for bit in the
tests; :data:`DEFAULT_LAYOUT` is the faster one in ``python -m morph.bench env`` (see
``docs/benchmarks.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from morph.envs import physics
from morph.envs.task import HORIZON, ReachEpisode, check_horizon
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecEnvSpec, VecObs
from morph.morphology import (
    MAX_LINKS,
    THETA_MAX,
    ChoiceSampler,
    Morphology,
    MorphologySampler,
    Sampler,
    parse_env_list,
    parse_spec,
)
from morph.seeding import MORPHOLOGY, TASK, check_seed, generator

LAYOUTS: tuple[str, ...] = ("shared", "per_arm")
"""Physics layouts: all arms in one PyBullet client, or one client per arm."""

DEFAULT_LAYOUT: str = "shared"
"""The layout used unless asked otherwise (the faster one at K = 16, see the module docstring)."""

ARM_SPACING: float = 10.0
"""Distance in metres between the bases of neighbouring arms in a shared client (observations
are relative to each base, so this only keeps the broadphase's bounding boxes apart)."""


STATE_FORMAT: int = 1
"""Version of the :meth:`MultiMorphologyVectorEnv.state_dict` layout."""


def _generator(state: dict[str, Any]) -> np.random.Generator:
    """A NumPy generator restored from ``Generator.bit_generator.state``."""
    name = state.get("bit_generator")
    if name != "PCG64":
        raise ValueError(f"saved random generator is {name!r}; expected 'PCG64'")
    bit_generator = np.random.PCG64()
    bit_generator.state = state  # type: ignore[assignment]
    return np.random.Generator(bit_generator)


class MultiMorphologyVectorEnv:
    """K planar arms reaching square goals, with padded observations (see :mod:`morph.layout`).

    Args:
        morphologies: a list of arms (:class:`Morphology` or spec strings; arm ``k`` is
            ``morphologies[k % len(morphologies)]``), a sampler (each arm re-drawn at each episode
            start), or a comma-separated ``--envs`` string (:func:`morph.morphology.parse_env_list`).
        num_envs: K; defaults to the length of the list (required with a sampler).
        n_max: padded link count of the observations and actions; defaults to the largest link
            count of the list (or the sampler's ``max_links``).
        seed: the run's seed (see the module docstring); ``None`` draws one at the first reset.
        horizon: steps after which an episode is truncated.
        layout: ``"shared"`` or ``"per_arm"`` (see the module docstring).

    Raises:
        ValueError: for an empty list, a bad spec, ``num_envs < 1``, an arm longer than ``n_max``
            or an unknown layout.
    """

    def __init__(
        self,
        morphologies: Sequence[Morphology | str] | Sampler | str,
        num_envs: int | None = None,
        n_max: int | None = None,
        seed: int | None = None,
        horizon: int = HORIZON,
        layout: str = DEFAULT_LAYOUT,
    ) -> None:
        if isinstance(morphologies, str):
            morphologies = parse_env_list(morphologies)
        self._sampler: Sampler | None = None
        self._choices: list[Morphology] = []
        if isinstance(morphologies, MorphologySampler | ChoiceSampler):
            self._sampler = morphologies
            if num_envs is None:
                raise ValueError("num_envs is required when arms are drawn from a sampler")
            largest = morphologies.max_links
        else:
            self._choices = [parse_spec(m) for m in morphologies]
            if not self._choices:
                raise ValueError("morphologies is empty; expected at least one arm or a sampler")
            largest = max(m.n_links for m in self._choices)
        if num_envs is None:
            num_envs = len(self._choices)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer; got {num_envs!r}")
        if n_max is None:
            n_max = largest
        if isinstance(n_max, bool) or not isinstance(n_max, int) or not 1 <= n_max <= MAX_LINKS:
            raise ValueError(f"n_max must be an integer in [1, {MAX_LINKS}]; got {n_max!r}")
        if largest > n_max:
            raise ValueError(
                f"an arm has {largest} links, more than n_max={n_max}; raise n_max or drop the arm"
            )
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}; got {layout!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ValueError(f"seed must be a non-negative integer or None; got {seed!r}")
        self.num_envs = num_envs
        self.n_max = n_max
        self.horizon = check_horizon(horizon)
        self.layout = layout
        self._seed = seed
        self._clients: list[int] = []
        if layout == "shared":
            self._clients = [physics.connect()]
        else:
            self._clients = [physics.connect() for _ in range(num_envs)]
        self._arms: list[physics.Arm | None] = [None] * num_envs
        self._episodes: list[ReachEpisode | None] = [None] * num_envs
        self._rngs: list[np.random.Generator] = []
        self._morph_rngs: list[np.random.Generator] = []
        self._mask = np.zeros((num_envs, n_max), dtype=bool)  # [K, N_max]
        self._started = False
        if self._sampler is None:
            for k in range(num_envs):
                self._load(k, self._choices[k % len(self._choices)])

    # --- properties ------------------------------------------------------------------------------

    @property
    def data_spec(self) -> VecEnvSpec:
        """The data contract of this env: token and global dims, ``n_max``, the action scale."""
        return VecEnvSpec(TOKEN_DIM, GLOBAL_DIM, self.n_max, THETA_MAX)

    @property
    def morphologies(self) -> list[Morphology]:
        """The current morphology of each arm (for a sampler: drawn at each episode start)."""
        self._check_started_for_sampler()
        return [ep.morphology for ep in self._live_episodes()]

    @property
    def mask(self) -> np.ndarray:
        """``[K, N_max]`` bool, True at each arm's real links (a copy)."""
        self._check_started_for_sampler()
        return self._mask.copy()

    def current_infos(self) -> list[dict[str, Any]]:
        """Each arm's ``distance``, ``hold`` and ``is_success`` now: after an auto-reset, what
        ``PlanarReacherEnv.reset`` returns as info for the new episode (for gymnasium adapters)."""
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before current_infos()")
        return [episode.observation()[1] for episode in self._live_episodes()]

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return not self._clients

    def _check_started_for_sampler(self) -> None:
        if self._sampler is not None and not self._started:
            raise RuntimeError("arms drawn from a sampler exist only after reset()")

    def _live_episodes(self) -> list[ReachEpisode]:
        episodes = [ep for ep in self._episodes if ep is not None]
        assert len(episodes) == self.num_envs
        return episodes

    # --- arms ------------------------------------------------------------------------------------

    def _client_of(self, k: int) -> int:
        return self._clients[0] if self.layout == "shared" else self._clients[k]

    def _load(self, k: int, morphology: Morphology) -> None:
        """Put ``morphology`` into slot ``k`` (reloading the body only if the arm changed)."""
        if morphology.n_links > self.n_max:
            raise ValueError(
                f"arm {k} ({morphology.label}) has {morphology.n_links} links, more than "
                f"n_max={self.n_max}"
            )
        old = self._arms[k]
        if old is not None and old.morphology == morphology:
            return
        if old is not None:
            old.remove()
        # Arms from a continuous sampler are all different: keep them out of the URDF cache.
        cache = not isinstance(self._sampler, MorphologySampler)
        base = (0.0, ARM_SPACING * k, 0.0) if self.layout == "shared" else (0.0, 0.0, 0.0)
        self._arms[k] = physics.Arm(self._client_of(k), morphology, base, cache=cache)
        self._episodes[k] = ReachEpisode(morphology, self.horizon)
        self._mask[k] = False
        self._mask[k, : morphology.n_links] = True

    def _start_episode(self, k: int) -> np.ndarray:
        """Begin arm ``k``'s next episode (drawing its morphology first for a sampler)."""
        if self._sampler is not None:
            self._load(k, self._sampler.sample(self._morph_rngs[k]))
        arm = self._arms[k]
        episode = self._episodes[k]
        assert arm is not None and episode is not None
        arm.reset(episode.reset(self._rngs[k]))
        obs, _ = episode.observation()
        return obs

    # --- gym-like API ----------------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, *, episode_seeds: Sequence[int] | None = None
    ) -> VecObs:
        """Start a new episode on every arm.

        Args:
            seed: the run's seed: arm ``k`` gets its own streams (see the module docstring).
                ``None`` uses the constructor's seed on the first reset (or a fresh random one),
                and otherwise continues every arm's random streams.
            episode_seeds: instead of ``seed``, one seed per arm: arm ``k`` starts exactly as
                ``PlanarReacherEnv.reset(seed=episode_seeds[k])`` (evaluation episodes).

        Returns:
            The padded first observations.
        """
        self._check_open()
        if seed is not None:
            check_seed(seed)
        if episode_seeds is not None:
            if seed is not None:
                raise ValueError("give reset() a seed or episode_seeds, not both")
            if len(episode_seeds) != self.num_envs:
                raise ValueError(
                    f"episode_seeds needs one seed per arm ({self.num_envs}); got "
                    f"{len(episode_seeds)}"
                )
            self._rngs = [seeding.np_random(check_seed(e))[0] for e in episode_seeds]
            self._morph_rngs = [generator(check_seed(e), MORPHOLOGY) for e in episode_seeds]
        else:
            if seed is None and not self._rngs:
                seed = self._seed
                if seed is None:
                    seed = int(np.random.SeedSequence().generate_state(1)[0] >> 1)
            if seed is not None:
                self._rngs = [generator(seed, TASK, k) for k in range(self.num_envs)]
                self._morph_rngs = [generator(seed, MORPHOLOGY, k) for k in range(self.num_envs)]
        flat = [self._start_episode(k) for k in range(self.num_envs)]
        self._started = True
        tokens, globals_ = self._new_buffers()
        for k, obs in enumerate(flat):
            self._write(tokens, globals_, k, obs)
        return VecObs(tokens, self._mask.copy(), globals_)

    def step(
        self, actions: np.ndarray
    ) -> tuple[VecObs, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every arm by one control step; arms whose episode ended are reset at once.

        Args:
            actions: ``[K, N_max]`` angular perturbations in radians. Entries at padded links
                (``mask`` False) are ignored; real entries are clipped to ``[-THETA_MAX,
                THETA_MAX]``.

        Returns:
            ``(obs, reward [K] float32, terminated [K] bool, truncated [K] bool, infos)``.
            ``obs`` holds each arm's next observation, the first of a new episode where one
            ended. ``infos`` describes the step just taken (before any reset): arrays
            ``is_success [K]``, ``distance [K]``, ``hold [K]``, ``n_links [K]``,
            ``episode_return [K]`` and ``episode_length [K]`` (both 0 where not done),
            ``morphology_label`` (K strings) and ``final_obs``, a :class:`VecObs` equal to ``obs``
            except where done, where it holds the last observation of the ended episode.

        Raises:
            ValueError: for a wrong shape or a non-finite real entry.
        """
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before step()")
        theta = self._check_actions(actions)  # [K, N_max]
        arms = self._arms
        episodes = self._live_episodes()
        for k, episode in enumerate(episodes):
            arm = arms[k]
            assert arm is not None
            arm.command(episode.targets(theta[k, : episode.n_links], self._rngs[k]))
        for client in self._clients:
            physics.step(client)

        k_envs = self.num_envs
        tokens, globals_ = self._new_buffers()  # [K, N_max, 4], [K, G]
        final_tokens, final_globals = self._new_buffers()  # [K, N_max, 4], [K, G]
        final_mask = self._mask.copy()  # [K, N_max]: the arms that acted
        reward = np.zeros(k_envs, dtype=np.float32)  # [K]
        terminated = np.zeros(k_envs, dtype=bool)  # [K]
        truncated = np.zeros(k_envs, dtype=bool)  # [K]
        is_success = np.zeros(k_envs, dtype=bool)  # [K]
        distance = np.zeros(k_envs, dtype=np.float64)  # [K]
        hold = np.zeros(k_envs, dtype=np.int64)  # [K]
        n_links = np.zeros(k_envs, dtype=np.int64)  # [K]
        episode_return = np.zeros(k_envs, dtype=np.float64)  # [K]
        episode_length = np.zeros(k_envs, dtype=np.int64)  # [K]
        labels: list[str] = []
        for k, episode in enumerate(episodes):
            arm = arms[k]
            assert arm is not None
            obs, r, term, trunc, info = episode.update(arm.angles())
            reward[k] = r
            terminated[k] = term
            truncated[k] = trunc
            is_success[k] = info["is_success"]
            distance[k] = info["distance"]
            hold[k] = info["hold"]
            n_links[k] = episode.n_links
            labels.append(episode.morphology.label)
            self._write(final_tokens, final_globals, k, obs)
            if term or trunc:
                episode_return[k] = episode.episode_return
                episode_length[k] = episode.steps
                obs = self._start_episode(k)
            self._write(tokens, globals_, k, obs)
        infos: dict[str, Any] = {
            "is_success": is_success,
            "distance": distance,
            "hold": hold,
            "n_links": n_links,
            "morphology_label": labels,
            "episode_return": episode_return,
            "episode_length": episode_length,
            "final_obs": VecObs(final_tokens, final_mask, final_globals),
        }
        return VecObs(tokens, self._mask.copy(), globals_), reward, terminated, truncated, infos

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue these episodes later, as plain Python values.

        The arms are at rest at the end of every control step, so joint angles, goals, counters
        and the random generators' states describe them completely; the result loads with
        ``torch.load(weights_only=True)``.
        """
        self._check_open()
        if not self._started:
            raise RuntimeError("call reset() before state_dict()")
        arms = []
        for k, episode in enumerate(self._live_episodes()):
            m = episode.morphology
            arms.append(
                {
                    "lengths": list(m.lengths),
                    "noise_u": None if m.noise_u is None else list(m.noise_u),
                    "beta": m.beta,
                    "episode": episode.state(),
                    "rng": self._rngs[k].bit_generator.state,
                    "morph_rng": self._morph_rngs[k].bit_generator.state,
                }
            )
        return {
            "format": STATE_FORMAT,
            "num_envs": self.num_envs,
            "n_max": self.n_max,
            "horizon": self.horizon,
            "arms": arms,
        }

    def load_state_dict(self, state: dict[str, Any]) -> VecObs:
        """Continue from a :meth:`state_dict` of a vector env built with the same arguments.

        Returns:
            The observation the saved env would have returned from its last call.

        Raises:
            ValueError: if the state is of another format or does not fit this env.
        """
        self._check_open()
        if state.get("format") != STATE_FORMAT:
            raise ValueError(
                f"vector-env state has format {state.get('format')!r}; expected {STATE_FORMAT}"
            )
        for key in ("num_envs", "n_max", "horizon"):
            if state[key] != getattr(self, key):
                raise ValueError(
                    f"vector-env state has {key}={state[key]}; this env has {getattr(self, key)}"
                )
        self._rngs = []
        self._morph_rngs = []
        tokens, globals_ = self._new_buffers()
        for k, saved in enumerate(state["arms"]):
            noise_u = saved["noise_u"]
            morphology = Morphology(
                tuple(saved["lengths"]),
                noise_u=None if noise_u is None else (noise_u[0], noise_u[1]),
                beta=saved["beta"],
            )
            self._load(k, morphology)
            episode = self._episodes[k]
            arm = self._arms[k]
            assert episode is not None and arm is not None
            episode.restore(saved["episode"])
            arm.reset(episode.angles)
            self._rngs.append(_generator(saved["rng"]))
            self._morph_rngs.append(_generator(saved["morph_rng"]))
            obs, _ = episode.observation()
            self._write(tokens, globals_, k, obs)
        self._started = True
        return VecObs(tokens, self._mask.copy(), globals_)

    def close(self) -> None:
        """Disconnect every physics client (safe to call more than once)."""
        for client in self._clients:
            physics.disconnect(client)
        self._clients = []

    def __del__(self) -> None:
        for client in getattr(self, "_clients", []):
            try:
                physics.disconnect(client)
            except Exception:
                pass

    def __enter__(self) -> MultiMorphologyVectorEnv:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- helpers ---------------------------------------------------------------------------------

    def _check_open(self) -> None:
        if not self._clients:
            raise RuntimeError("this MultiMorphologyVectorEnv is closed; make a new one")

    def _new_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        tokens = np.zeros((self.num_envs, self.n_max, TOKEN_DIM), dtype=np.float32)  # [K, N_max, 4]
        globals_ = np.zeros((self.num_envs, GLOBAL_DIM), dtype=np.float32)  # [K, G]
        return tokens, globals_

    def _write(self, tokens: np.ndarray, globals_: np.ndarray, k: int, flat: np.ndarray) -> None:
        """Copy arm ``k``'s flat observation ``[4 N + G]`` into row ``k`` of the padded buffers."""
        n = (flat.shape[0] - GLOBAL_DIM) // TOKEN_DIM
        tokens[k, :n] = flat[: TOKEN_DIM * n].reshape(n, TOKEN_DIM)
        tokens[k, n:] = 0.0
        globals_[k] = flat[TOKEN_DIM * n :]

    def _check_actions(self, actions: Any) -> np.ndarray:
        """Validate ``[K, N_max]`` actions on real links; return them clipped, pads zeroed."""
        shape = (self.num_envs, self.n_max)
        expected = (
            f"actions must have shape {shape} (num_envs, n_max): angular perturbations in radians"
        )
        try:
            theta = np.array(actions, dtype=np.float64)  # [K, N_max], a copy
        except (TypeError, ValueError):
            raise ValueError(f"{expected}; got a non-numeric {type(actions).__name__}") from None
        if theta.shape != shape:
            raise ValueError(f"{expected}; got shape {theta.shape}")
        theta[~self._mask] = 0.0  # padded entries are ignored
        finite = np.isfinite(theta)  # [K, N_max]
        if not finite.all():
            k = int(np.argwhere(~finite)[0, 0])
            n = int(self._mask[k].sum())
            raise ValueError(
                f"{expected}, finite on real links; arm {k} ({n} links) got {theta[k, :n].tolist()}"
            )
        return np.clip(theta, -THETA_MAX, THETA_MAX, out=theta)  # [K, N_max]
