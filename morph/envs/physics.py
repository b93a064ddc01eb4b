"""PyBullet plumbing: a configured headless physics client and one arm (a loaded chain) in it.

Every function takes an explicit ``physicsClientId``; nothing here touches PyBullet's implicit
global client, so any number of clients coexist in one process.

Chosen constants (see ``docs/env.md``):

* physics step :data:`PHYSICS_DT` = 1/240 s, :data:`SUBSTEPS` = 4 per action, so the control rate
  is 60 Hz (:data:`CONTROL_DT` = 1/60 s). One ``stepSimulation`` call runs the four substeps.
* Zero gravity: the arm lies on a frictionless top-down table, so gravity does no work on it.
* Position servos (``POSITION_CONTROL``) with :data:`POSITION_GAIN` = 1 and :data:`VELOCITY_GAIN`
  = 1: PyBullet's joint motor then asks for the velocity that closes the position error in one
  substep and, once there, for zero velocity, so each commanded increment is reached after the
  first substep and the arm is at rest at the end of every control step (the observation, which has
  no velocities, is then the full state). The force limit of each joint is its URDF effort limit
  (:func:`morph.envs.urdf.joint_efforts`).
* The constraint solver is PyBullet's exact MLCP solver (Dantzig) rather than its default iterative
  one: the joint motors of a chain are coupled, and with 50 projected Gauss-Seidel iterations an
  8-link arm misses its targets by up to 0.4 rad, with the exact solver by less than 1e-14 rad;
  the exact solver is also faster on these small chains (``python -m morph.bench env``).
* No contacts: self-collision is off and every link's collision filter is cleared, so arms
  sharing a client never touch (the reach task has no obstacles). The links keep their collision
  shapes all the same: Bullet forms its simulation islands from them, and without any, all arms
  of a shared client become one island whose joint motors are solved as one constraint system
  (4x slower at 16 arms of 16 links in an exploratory run).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence

from morph.envs.bullet import p
from morph.envs.urdf import joint_efforts, render_urdf, urdf_path
from morph.morphology import Morphology

PHYSICS_DT: float = 1.0 / 240.0
"""Length of one physics substep in seconds."""

SUBSTEPS: int = 4
"""Physics substeps per control step (action)."""

CONTROL_DT: float = PHYSICS_DT * SUBSTEPS
"""Length of one control step in seconds (1/60 s: a 60 Hz controller)."""

POSITION_GAIN: float = 1.0
"""PyBullet ``positionGain`` of every joint servo (1: close the error in one substep)."""

VELOCITY_GAIN: float = 1.0
"""PyBullet ``velocityGain`` of every joint servo (1: ask for zero velocity at the target)."""


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level prints on file descriptor 1 (PyBullet announces solver switches)."""
    with contextlib.suppress(AttributeError, OSError, ValueError):
        sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no file descriptor 1: nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        with contextlib.suppress(Exception):
            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def connect() -> int:
    """A new headless (``DIRECT``) PyBullet client configured as documented above.

    Returns:
        The client's ``physicsClientId``.
    """
    client = p.connect(p.DIRECT)
    if client < 0:
        raise RuntimeError("PyBullet could not open a DIRECT physics client")
    p.setGravity(0.0, 0.0, 0.0, physicsClientId=client)
    with _quiet_stdout():
        p.setPhysicsEngineParameter(
            fixedTimeStep=CONTROL_DT,
            numSubSteps=SUBSTEPS,
            constraintSolverType=p.CONSTRAINT_SOLVER_LCP_DANTZIG,
            physicsClientId=client,
        )
    return client


def disconnect(client: int) -> None:
    """Disconnect ``client`` if it is still connected (safe to call twice)."""
    if client >= 0 and p.isConnected(physicsClientId=client):
        p.disconnect(physicsClientId=client)


def step(client: int) -> None:
    """Advance ``client`` by one control step (:data:`SUBSTEPS` physics substeps)."""
    p.stepSimulation(physicsClientId=client)


class Arm:
    """One planar chain loaded into a physics client, driven by position servos.

    Joint ``i`` of the morphology is PyBullet joint ``i``; the fingertip is link ``N``.

    Args:
        client: the ``physicsClientId`` to load into.
        morphology: the arm.
        base_position: where the base joint sits in the world, in metres (arms sharing a client
            may overlap, as they never collide; apart, they leave the broadphase less to do).
        cache: load the URDF from the on-disk cache (:func:`morph.envs.urdf.urdf_path`). With False
            the URDF goes to a temporary file that is deleted once loaded: for arms drawn from a
            continuous sampler, which would otherwise leave one cached file per episode.
    """

    def __init__(
        self,
        client: int,
        morphology: Morphology,
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        *,
        cache: bool = True,
    ) -> None:
        self.client = client
        self.morphology = morphology
        self.n_links = morphology.n_links
        if cache:
            self.body = self._load(str(urdf_path(morphology)), base_position)
        else:
            fd, tmp = tempfile.mkstemp(prefix="morph-", suffix=".urdf")
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as handle:
                    handle.write(render_urdf(morphology))
                self.body = self._load(tmp, base_position)
            finally:
                os.unlink(tmp)
        for link in range(-1, self.n_links + 1):  # base, N links, fingertip
            p.setCollisionFilterGroupMask(self.body, link, 0, 0, physicsClientId=client)
            p.changeDynamics(
                self.body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=client
            )
        self._joints = list(range(self.n_links))
        self._forces = list(joint_efforts(morphology.lengths))
        self._kp = [POSITION_GAIN] * self.n_links
        self._kd = [VELOCITY_GAIN] * self.n_links

    def _load(self, path: str, base_position: Sequence[float]) -> int:
        return p.loadURDF(
            path,
            basePosition=list(base_position),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.client,
        )

    def reset(self, angles: Sequence[float]) -> None:
        """Place the joints at ``angles`` (radians) at rest, and hold them there."""
        targets = [float(a) for a in angles]
        p.resetJointStatesMultiDof(
            self.body,
            self._joints,
            targetValues=[[a] for a in targets],
            targetVelocities=[[0.0] for _ in targets],
            physicsClientId=self.client,
        )
        self.command(targets)

    def command(self, targets: list[float]) -> None:
        """Set the servo targets (joint angles in radians) for the next control step."""
        p.setJointMotorControlArray(
            self.body,
            self._joints,
            p.POSITION_CONTROL,
            targetPositions=targets,
            forces=self._forces,
            positionGains=self._kp,
            velocityGains=self._kd,
            physicsClientId=self.client,
        )

    def angles(self) -> list[float]:
        """The joint angles in radians, base to tip (one ``getJointStates`` call)."""
        return [
            s[0] for s in p.getJointStates(self.body, self._joints, physicsClientId=self.client)
        ]

    def remove(self) -> None:
        """Remove the arm's body from its client (if the client is still connected)."""
        if p.isConnected(physicsClientId=self.client):
            p.removeBody(self.body, physicsClientId=self.client)
