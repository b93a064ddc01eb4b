"""Adapters that let other RL libraries (Stable-Baselines3, TorchRL, gymnasium's tools) use morph's
arms: fixed-size observation spaces and unit action spaces.

morph's own envs speak the layout of :mod:`morph.layout`: a single arm observes a flat
``(4 N + 1,)`` array and acts in radians ``(N,)``; the vector env returns a padded
:class:`morph.layout.VecObs` and is not a ``gymnasium.vector.VectorEnv``. Libraries that build
one network for one fixed observation space need instead

* :class:`PaddedArmEnv`: a ``gymnasium.Wrapper`` of one :class:`morph.envs.PlanarReacherEnv` whose
  observation is padded to ``n_max`` links and whose action is ``Box(-1, 1, (n_max,))``; several
  arms padded alike (:func:`padded_env_fns`) share one observation and action space, so that an
  SB3 ``DummyVecEnv`` (or ``gymnasium.vector.SyncVectorEnv``) trains one agent on all of them;
* :class:`MorphVectorEnv`: a ``gymnasium.vector.VectorEnv`` over
  :class:`morph.envs.MultiMorphologyVectorEnv` (its K arms stepped together, link counts mixed
  or drawn from a sampler), in the same spaces.

Observation formats (:data:`OBS_FORMATS`), for one arm padded to ``N_max`` links:

* ``"box"``: ``Box`` of shape ``(5 N_max + GLOBAL_DIM,)`` float32: the link tokens
  ``[N_max, 4]`` flattened row by row (zeros at padded links), then the link mask as 0/1
  ``[N_max]``, then the globals ``[GLOBAL_DIM]``; for MLP policies (SB3's ``MlpPolicy``).
* ``"dict"``: ``Dict(tokens=Box [N_max, 4], mask=MultiBinary(N_max), globals=Box [GLOBAL_DIM])``,
  the :class:`~morph.layout.VecObs` fields of one arm; for SB3's ``MultiInputPolicy`` or a
  TorchRL network that uses the mask.

Bounds follow :class:`morph.envs.PlanarReacherEnv`: link end points within ``reach`` of the base,
goal offsets within ``2 * reach``, with ``reach`` the largest of the arms that share the space.

Actions are unit actions: entry ``a_i`` in ``[-1, 1]`` asks joint ``i`` for ``a_i * THETA_MAX``
radians (:data:`morph.morphology.THETA_MAX`); entries past the arm's link count are ignored.
:func:`to_vecobs` turns either observation format back into a :class:`~morph.layout.VecObs`, so
that a morph policy (:func:`morph.load_policy`) acts on these envs.

Autoreset (:class:`MorphVectorEnv`): ``AutoresetMode.SAME_STEP``, as gymnasium documents it for
``SyncVectorEnv(..., autoreset_mode=AutoresetMode.SAME_STEP)``: the step that ends an episode
returns the next episode's first observation, and ``infos["final_obs"]`` (an object array, None
where ``infos["_final_obs"]`` is False) and ``infos["final_info"]`` hold the ended episode's last
observation and info. (``NEXT_STEP`` cannot be offered: the K arms step together, so one arm cannot
spend a step on its reset.)
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from morph.envs.reacher import PlanarReacherEnv
from morph.envs.task import HORIZON
from morph.envs.vector import DEFAULT_LAYOUT, MultiMorphologyVectorEnv
from morph.layout import GLOBAL_DIM, TOKEN_DIM, VecObs, pad_flat_obs
from morph.morphology import (
    MAX_LINKS,
    THETA_MAX,
    ChoiceSampler,
    L,
    Morphology,
    MorphologySampler,
    Sampler,
    parse_env_list,
    parse_spec,
)

OBS_FORMATS: tuple[str, ...] = ("box", "dict")
"""Observation formats of the adapters (see the module docstring)."""

Arms = Sequence[Morphology | str] | Sampler | str
"""Arms as :class:`morph.envs.MultiMorphologyVectorEnv` takes them: a list, a sampler, a spec."""


# --- spaces and conversions ----------------------------------------------------------------------


def max_reach(arms: Sequence[Morphology] | Sampler) -> float:
    """The largest fingertip distance from the base that any of ``arms`` can have, in metres."""
    if isinstance(arms, MorphologySampler):
        return arms.n_links[1] * arms.length_range[1] * L
    if isinstance(arms, ChoiceSampler):
        return max(m.reach for m in arms.choices)
    return max(m.reach for m in arms)


def _check_format(obs_format: str) -> None:
    if obs_format not in OBS_FORMATS:
        raise ValueError(f"obs_format must be one of {OBS_FORMATS}; got {obs_format!r}")


def padded_observation_space(n_max: int, reach: float, obs_format: str = "box") -> gym.Space[Any]:
    """The observation space of one arm padded to ``n_max`` links (see the module docstring)."""
    _check_format(obs_format)
    slack = 1e-6 * reach
    bound = np.array([reach, reach, 2 * reach, 2 * reach], dtype=np.float64) + slack  # [4]
    token_high = np.tile(bound, (n_max, 1)).astype(np.float32)  # [N_max, 4]
    globals_low = np.full(GLOBAL_DIM, -slack, dtype=np.float32)  # [G]
    globals_high = np.full(GLOBAL_DIM, 1.0 + slack, dtype=np.float32)  # [G]
    if obs_format == "dict":
        return gym.spaces.Dict(
            {
                "tokens": gym.spaces.Box(-token_high, token_high, dtype=np.float32),
                "mask": gym.spaces.MultiBinary(n_max),
                "globals": gym.spaces.Box(globals_low, globals_high, dtype=np.float32),
            }
        )
    low = np.concatenate([-token_high.ravel(), np.zeros(n_max, np.float32), globals_low])
    high = np.concatenate([token_high.ravel(), np.ones(n_max, np.float32), globals_high])
    return gym.spaces.Box(low, high, dtype=np.float32)  # [5 N_max + G]


def unit_action_space(n_max: int) -> gym.spaces.Box:
    """``Box(-1, 1, (n_max,))``: unit actions, scaled by ``THETA_MAX`` into radians."""
    return gym.spaces.Box(-1.0, 1.0, shape=(n_max,), dtype=np.float32)


def from_vecobs(obs: VecObs, obs_format: str = "box") -> np.ndarray | dict[str, np.ndarray]:
    """A :class:`VecObs` of K arms as a batch of adapter observations (leading axis K)."""
    _check_format(obs_format)
    if obs_format == "dict":
        return {
            "tokens": obs.tokens.astype(np.float32),  # [K, N_max, 4]
            "mask": obs.mask.astype(np.int8),  # [K, N_max]
            "globals": obs.globals.astype(np.float32),  # [K, G]
        }
    k = obs.tokens.shape[0]
    return np.concatenate(
        [obs.tokens.reshape(k, -1), obs.mask.astype(np.float32), obs.globals], axis=1
    ).astype(np.float32)  # [K, 5 N_max + G]


def to_vecobs(obs: np.ndarray | Mapping[str, np.ndarray], n_max: int | None = None) -> VecObs:
    """An adapter observation (either format; one arm or a batch) as a :class:`VecObs` of K arms.

    Args:
        obs: a ``"box"`` array ``[5 N_max + G]`` or ``[K, 5 N_max + G]``, or a ``"dict"`` one.
        n_max: unused for ``"dict"``; for ``"box"``, inferred from the width when None.
    """
    if isinstance(obs, Mapping):
        tokens = np.asarray(obs["tokens"], dtype=np.float32)
        batched = tokens.ndim == 3
        mask = np.asarray(obs["mask"]).astype(bool)
        globals_ = np.asarray(obs["globals"], dtype=np.float32)
        if not batched:
            tokens, mask, globals_ = tokens[None], mask[None], globals_[None]
        return VecObs(tokens, mask, globals_)  # [K, N_max, 4], [K, N_max], [K, G]
    flat = np.asarray(obs, dtype=np.float32)
    if flat.ndim == 1:
        flat = flat[None]
    width = flat.shape[-1]
    if n_max is None:
        n_max = (width - GLOBAL_DIM) // (TOKEN_DIM + 1)
    if flat.ndim != 2 or width != (TOKEN_DIM + 1) * n_max + GLOBAL_DIM:
        raise ValueError(
            f"a 'box' observation must have shape (5 * n_max + {GLOBAL_DIM},) or "
            f"(K, 5 * n_max + {GLOBAL_DIM}) with n_max={n_max}; got {np.shape(obs)}"
        )
    k, n_tok = flat.shape[0], TOKEN_DIM * n_max
    tokens = flat[:, :n_tok].reshape(k, n_max, TOKEN_DIM)  # [K, N_max, 4]
    mask = flat[:, n_tok : n_tok + n_max] > 0.5  # [K, N_max]
    return VecObs(tokens, mask, flat[:, n_tok + n_max :])


def unit_to_radians(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Unit actions of ``shape``, clipped to ``[-1, 1]`` and times ``THETA_MAX`` (float64)."""
    expected = f"actions must have shape {shape}: unit actions in [-1, 1], one per padded link"
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{expected}; got a non-numeric {type(actions).__name__}") from None
    if a.shape != shape:
        raise ValueError(f"{expected}; got shape {a.shape}")
    return np.clip(a, -1.0, 1.0) * THETA_MAX


# --- one arm -------------------------------------------------------------------------------------


class PaddedArmEnv(gym.Wrapper[Any, np.ndarray, np.ndarray, np.ndarray]):
    """One arm with a fixed-size observation (padded to ``n_max`` links) and unit actions.

    Args:
        env: a :class:`morph.envs.PlanarReacherEnv` (or a wrapper of one), or the morphology to
            build one from (a :class:`Morphology` or a spec string such as ``"env4"``).
        n_max: the padded link count; defaults to the arm's.
        obs_format: ``"box"`` or ``"dict"`` (see the module docstring).
        reach: the bound scale of the observation space, at least the arm's reach; arms that
            share one space pass the largest (:func:`padded_env_fns` does).
        **env_kwargs: arguments of :class:`PlanarReacherEnv` (``horizon``, ``render_mode``, ...)
            when ``env`` is a morphology.

    Raises:
        ValueError: for an env that is not a ``PlanarReacherEnv``, an arm longer than ``n_max``,
            a ``reach`` below the arm's, or an unknown format.
    """

    def __init__(
        self,
        env: gym.Env[np.ndarray, np.ndarray] | Morphology | str = "env1",
        n_max: int | None = None,
        *,
        obs_format: str = "box",
        reach: float | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(env, Morphology | str):
            env = PlanarReacherEnv(env, **env_kwargs)
        elif env_kwargs:
            raise ValueError(
                f"env_kwargs {sorted(env_kwargs)} build an env from a morphology; got an env"
            )
        base = env.unwrapped
        if not isinstance(base, PlanarReacherEnv):
            raise ValueError(
                "PaddedArmEnv wraps a PlanarReacherEnv (or a wrapper of one); got "
                f"{type(base).__name__}"
            )
        _check_format(obs_format)
        n_links = base.n_links
        n_max = n_links if n_max is None else n_max
        if (
            isinstance(n_max, bool)
            or not isinstance(n_max, int)
            or not n_links <= n_max <= MAX_LINKS
        ):
            raise ValueError(
                f"n_max must be an integer in [{n_links}, {MAX_LINKS}] for this {n_links}-link arm; "
                f"got {n_max!r}"
            )
        reach = base.morphology.reach if reach is None else float(reach)
        if not reach >= base.morphology.reach:
            raise ValueError(
                f"reach must be at least the arm's reach {base.morphology.reach} m; got {reach}"
            )
        super().__init__(env)
        self.n_links = n_links
        self.n_max = n_max
        self.obs_format = obs_format
        self.observation_space = padded_observation_space(n_max, reach, obs_format)
        self.action_space = unit_action_space(n_max)

    def observation(self, flat: np.ndarray) -> np.ndarray | dict[str, np.ndarray]:
        """The arm's flat observation ``[4 N + G]`` in this wrapper's format."""
        padded = from_vecobs(pad_flat_obs([flat], [self.n_links], self.n_max), self.obs_format)
        if isinstance(padded, dict):
            return {key: value[0] for key, value in padded.items()}
        return padded[0]  # [5 N_max + G]

    def radians(self, action: Any) -> np.ndarray:
        """``[N]`` radians for a unit action ``[N_max]`` (clipped; padded entries dropped)."""
        return unit_to_radians(action, (self.n_max,))[: self.n_links]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the arm (see :meth:`PlanarReacherEnv.reset`) and pad its observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with a unit action ``[N_max]``: ``action[:N] * THETA_MAX`` radians reach the arm."""
        obs, reward, terminated, truncated, info = self.env.step(self.radians(action))
        return self.observation(obs), reward, terminated, truncated, info


def padded_env_fns(
    morphologies: Sequence[Morphology | str] | str,
    n_max: int | None = None,
    *,
    obs_format: str = "box",
    **env_kwargs: Any,
) -> list[Callable[[], PaddedArmEnv]]:
    """Makers of :class:`PaddedArmEnv` for a fixed set of arms, all in one space.

    For ``stable_baselines3.common.vec_env.DummyVecEnv(padded_env_fns(["1-1", "env1"]))`` or
    ``gymnasium.vector.SyncVectorEnv(...)``: ``n_max`` defaults to the largest link count and the
    bounds to the largest reach of the set.
    """
    if isinstance(morphologies, str):
        parsed = parse_env_list(morphologies)
        if not isinstance(parsed, list):
            raise ValueError(
                f"padded_env_fns takes a list of arms, not a sampler ({morphologies!r}); use "
                "MorphVectorEnv for arms drawn from a sampler"
            )
        arms = parsed
    else:
        arms = [parse_spec(m) for m in morphologies]
    if not arms:
        raise ValueError("padded_env_fns needs at least one arm; got an empty list")
    n_max = max(m.n_links for m in arms) if n_max is None else n_max
    reach = max_reach(arms)
    return [
        functools.partial(PaddedArmEnv, m, n_max, obs_format=obs_format, reach=reach, **env_kwargs)
        for m in arms
    ]


# --- K arms --------------------------------------------------------------------------------------


class MorphVectorEnv(VectorEnv[Any, np.ndarray, np.ndarray]):
    """:class:`morph.envs.MultiMorphologyVectorEnv` as a ``gymnasium.vector.VectorEnv``.

    Arguments as for :class:`MultiMorphologyVectorEnv` (``morphologies``, ``num_envs``,
    ``n_max``, ``seed``, ``horizon``, ``layout``), plus ``obs_format``. Sub-env ``k`` observes
    and acts as ``PaddedArmEnv(arm_k, n_max, reach=...)`` does, all in one space. Autoreset is
    ``SAME_STEP`` (see the module docstring); the morph env is :attr:`morph_env`.

    ``reset(seed=s)`` with an integer seeds the arms as morph does (:mod:`morph.seeding`, arm
    ``k`` from its own stream); ``reset(seed=[s_0, ..., s_{K-1}])`` starts sub-env ``k`` exactly as
    ``PlanarReacherEnv.reset(seed=s_k)``, as ``SyncVectorEnv`` does with a list.

    Infos: ``distance``, ``hold``, ``is_success`` per sub-env (each with its ``_key`` mask), of
    the step just taken or, where an episode ended, of the new episode's start (what
    ``PlanarReacherEnv.reset`` returns); ``final_info`` holds, where one ended, its last step's
    ``distance``, ``hold``, ``is_success``, ``episode_return``, ``episode_length``, ``n_links``
    and ``morphology_label``.
    """

    def __init__(
        self,
        morphologies: Arms,
        num_envs: int | None = None,
        n_max: int | None = None,
        seed: int | None = None,
        horizon: int = HORIZON,
        layout: str = DEFAULT_LAYOUT,
        *,
        obs_format: str = "box",
    ) -> None:
        _check_format(obs_format)
        if isinstance(morphologies, str):
            morphologies = parse_env_list(morphologies)
        arms: list[Morphology] | Sampler
        if isinstance(morphologies, MorphologySampler | ChoiceSampler):
            arms = morphologies
        else:
            arms = [parse_spec(m) for m in morphologies]
        self.morph_env = MultiMorphologyVectorEnv(arms, num_envs, n_max, seed, horizon, layout)
        self.num_envs = self.morph_env.num_envs
        self.n_max = self.morph_env.n_max
        self.obs_format = obs_format
        self.single_observation_space = padded_observation_space(
            self.n_max, max_reach(arms), obs_format
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = unit_action_space(self.n_max)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Start a new episode on every sub-env; returns ``(obs, infos)``."""
        if options:
            raise ValueError(f"MorphVectorEnv.reset takes no options; got {sorted(options)}")
        if seed is None or isinstance(seed, int):
            obs = self.morph_env.reset(seed)
        else:
            obs = self.morph_env.reset(episode_seeds=list(seed))
        return from_vecobs(obs, self.obs_format), self._start_infos()

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env with unit actions ``[K, N_max]``; ended episodes restart at once."""
        radians = unit_to_radians(actions, (self.num_envs, self.n_max))  # [K, N_max]
        obs, reward, terminated, truncated, step_info = self.morph_env.step(radians)
        done = terminated | truncated  # [K]
        infos = {key: step_info[key].copy() for key in ("distance", "hold", "is_success")}
        infos.update({f"_{key}": np.ones(self.num_envs, dtype=bool) for key in list(infos)})
        if done.any():
            started = self._start_infos()  # where an episode ended: the next one's start
            for key in ("distance", "hold", "is_success"):
                infos[key] = np.where(done, started[key], infos[key])
            final = from_vecobs(step_info["final_obs"], self.obs_format)
            final_obs = np.full(self.num_envs, None, dtype=object)  # [K]
            for k in np.flatnonzero(done):
                final_obs[k] = (
                    {key: value[k] for key, value in final.items()}
                    if isinstance(final, dict)
                    else final[k]
                )
            final_info: dict[str, Any] = {}
            labels = np.array(step_info["morphology_label"], dtype=object)  # [K]
            for key in (
                "distance",
                "hold",
                "is_success",
                "episode_return",
                "episode_length",
                "n_links",
            ):
                final_info[key] = np.where(done, step_info[key], np.zeros_like(step_info[key]))
                final_info[f"_{key}"] = done.copy()
            final_info["morphology_label"] = np.full(self.num_envs, None, dtype=object)
            final_info["morphology_label"][done] = labels[done]
            final_info["_morphology_label"] = done.copy()
            infos.update(final_obs=final_obs, _final_obs=done.copy(), final_info=final_info)
        return from_vecobs(obs, self.obs_format), reward, terminated, truncated, infos

    def _start_infos(self) -> dict[str, Any]:
        """What ``PlanarReacherEnv`` tells of each arm's current state (with ``_key`` masks)."""
        states = self.morph_env.current_infos()
        infos: dict[str, Any] = {
            "distance": np.array([s["distance"] for s in states], dtype=np.float64),
            "hold": np.array([s["hold"] for s in states], dtype=np.int64),
            "is_success": np.array([s["is_success"] for s in states], dtype=bool),
        }
        for key in list(infos):
            infos[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        """Close the morph env's physics clients."""
        self.morph_env.close()
