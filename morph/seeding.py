"""A run's random streams, all derived from its one seed with :class:`numpy.random.SeedSequence`.

Each purpose has its own spawn key, and each training arm its own child within it, so that no
two streams of a run, and no two runs of different seeds, replay each other:

* arm ``k``'s task draws (initial angles, goals, joint noise) come from the seed sequence
  ``SeedSequence(seed, spawn_key=(TASK, k))``, and its morphology draws (for a sampler) from
  ``(MORPHOLOGY, k)``. With ``seed + k`` instead (as before), arm ``k + 1`` of seed ``s`` replayed
  arm ``k`` of seed ``s + 1``;
* evaluation episode ``e`` is the env reset with ``seed=e``, ``SeedSequence(e)`` with an empty
  spawn key (:mod:`morph.evaluation`): a different sequence from every training stream, so an
  evaluation goal is never a training goal by construction of the seeds (before, the training arms
  started from the goals of evaluation episodes ``0 ... K-1``);
* the networks' initialisation, the policy's samples, the replay buffer's draws and the trainer's
  warm-up actions each get one integer seed (:func:`purpose_seed`) or generator
  (:func:`generator`), as does hindsight relabelling.
"""

from __future__ import annotations

import numpy as np

TASK: int = 0
"""Spawn key of the training arms' task streams."""
MORPHOLOGY: int = 1
"""Spawn key of the training arms' morphology streams (a sampler's draws)."""
NETWORKS: int = 2
"""Spawn key of the networks' initialisation."""
POLICY: int = 3
"""Spawn key of the policy's samples (acting and updating)."""
BUFFER: int = 4
"""Spawn key of the replay buffer's index draws."""
EXPLORATION: int = 5
"""Spawn key of the trainer's uniform warm-up actions."""
HINDSIGHT: int = 6
"""Spawn key of hindsight relabelling's choice of future steps."""


def check_seed(seed: object) -> int:
    """``seed`` if it is a non-negative int, else a ValueError saying so."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


def sequence(seed: int, purpose: int, index: int = 0) -> np.random.SeedSequence:
    """The seed sequence of stream ``index`` of ``purpose`` in the run seeded ``seed``."""
    return np.random.SeedSequence(check_seed(seed), spawn_key=(purpose, index))


def generator(seed: int, purpose: int, index: int = 0) -> np.random.Generator:
    """A PCG64 generator on :func:`sequence` (the bit generator gymnasium's envs use)."""
    return np.random.Generator(np.random.PCG64(sequence(seed, purpose, index)))


def purpose_seed(seed: int, purpose: int) -> int:
    """A 63-bit integer seed for ``purpose`` (for torch generators, which take one int)."""
    return int(sequence(seed, purpose).generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))
