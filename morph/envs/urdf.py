"""URDF files of planar chains, rendered from ``urdf_templates/planar_chain.urdf.j2``.

The chain has a fixed ``base`` at the origin, ``N`` revolute joints about ``+z`` (URDF
``continuous``: revolute without angle limits) and ``N`` capsules lying along ``+x`` of their link
frames, so the whole arm lies in the x-y plane. Joint ``i + 1`` sits at the far end of link ``i``;
a fixed joint puts a near-massless ``fingertip`` link at the far end of the last link. In PyBullet
the revolute joints are indices ``0 ... N-1`` (link ``i``'s frame is its joint) and the fingertip is
link ``N``.

Masses and inertias follow from the geometry. Link ``i`` is a solid capsule of radius
:data:`LINK_RADIUS` and density :data:`LINK_DENSITY`: a cylinder from joint to joint (length
``l_i``) with a hemispherical cap at each end, so a 0.25 m link weighs 0.348 kg (see
:func:`capsule_inertia`). The joint servos are sized for what they carry: joint ``i``'s effort
limit is :data:`SERVO_ACCEL` times the inertia of links ``i ... N`` about joint ``i`` with the
arm stretched (its worst case; see :func:`joint_efforts`).

Rendering is deterministic (numbers are written as their shortest round-trip ``repr``), and the
text is cached on disk by its SHA-256 under :func:`cache_dir` (``$MORPH_CACHE_DIR/urdf`` or
``~/.cache/morph/urdf``), written atomically, so concurrent processes never see a partial file.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

import jinja2

from morph.atomic import atomic_write_bytes
from morph.morphology import MAX_LINKS, Morphology

LINK_RADIUS: float = 0.02
"""Radius of every link capsule, in metres."""

LINK_DENSITY: float = 1000.0
"""Density of the link capsules in kg/m^3 (water; roughly a hollow plastic or carbon arm)."""

JOINT_DAMPING: float = 0.01
"""Viscous damping of every joint in N m s/rad (small: the position servo does the damping)."""

SERVO_ACCEL: float = 40_000.0
"""Angular acceleration, in rad/s^2, that each joint's effort limit gives its stretched load.

:mod:`morph.envs` servos close a position error within one 1/240 s substep and stop in the next,
so an increment of ``THETA_MAX = 0.2`` rad needs ``0.2 * 240**2 = 11,520`` rad/s^2, more with the
noise model and the pull of the other joints. In the servo table of ``python -m morph.bench env``,
16-link arms miss random increments by up to 0.2 rad with a quarter of this value and track all
of them with half of it; this value doubles that.
"""

JOINT_VELOCITY: float = 100.0
"""Velocity limit written into the URDF in rad/s (informative: PyBullet's position servo ignores it)."""

FINGERTIP_MASS: float = 1e-4
"""Mass of the fingertip link in kg: near zero, but non-zero as PyBullet prefers."""

FINGERTIP_RADIUS: float = 0.025
"""Radius of the fingertip's visual sphere, in metres (visual only)."""

BASE_RADIUS: float = 0.04
"""Radius of the base's visual disc, in metres (visual only; the base is fixed)."""

TEMPLATE_NAME: str = "planar_chain.urdf.j2"
"""File name of the chain template inside the ``urdf_templates`` package."""

CACHE_ENV_VAR: str = "MORPH_CACHE_DIR"
"""Environment variable that overrides the cache root (URDFs go to ``$MORPH_CACHE_DIR/urdf``)."""


def _num(x: float) -> str:
    return repr(float(x))


def capsule_inertia(
    length: float, radius: float = LINK_RADIUS, density: float = LINK_DENSITY
) -> tuple[float, float, float]:
    """Mass and principal inertias of a solid capsule lying along ``x``.

    The capsule is a cylinder of the given length with a hemisphere of the same radius at each
    end (so it is ``length + 2 * radius`` long overall), centred on its centre of mass.

    Args:
        length: length of the cylindrical part in metres (the joint-to-joint distance).
        radius: radius in metres.
        density: density in kg/m^3.

    Returns:
        ``(mass, I_axial, I_perpendicular)`` in kg and kg m^2 about the centre of mass;
        ``I_axial`` is about ``x``, ``I_perpendicular`` about ``y`` and ``z``.
    """
    r2 = radius * radius
    m_cyl = density * math.pi * r2 * length
    m_caps = density * 4.0 / 3.0 * math.pi * r2 * radius  # both hemispheres together
    axial = 0.5 * m_cyl * r2 + 0.4 * m_caps * r2
    # Each hemisphere: 83/320 m r^2 about its own centroid, which lies 3r/8 beyond the cylinder.
    perp = m_cyl * (length * length / 12.0 + r2 / 4.0) + m_caps * (
        0.4 * r2 + length * length / 4.0 + 3.0 * length * radius / 8.0
    )
    return m_cyl + m_caps, axial, perp


def joint_efforts(lengths: Sequence[float]) -> tuple[float, ...]:
    """Effort limit of each joint in N m: :data:`SERVO_ACCEL` times its stretched distal inertia.

    Joint ``i`` carries links ``i ... N`` (and the fingertip). Their inertia about joint ``i`` is
    largest with the arm stretched out; that worst case, times :data:`SERVO_ACCEL`, is the limit.
    """
    values = _check_lengths(lengths)
    efforts = []
    for i in range(len(values)):
        inertia = 0.0
        start = 0.0  # distance from joint i to the near joint of link j
        for length in values[i:]:
            mass, _, perp = capsule_inertia(length)
            com = start + 0.5 * length
            inertia += perp + mass * com * com
            start += length
        inertia += FINGERTIP_MASS * start * start
        efforts.append(SERVO_ACCEL * inertia)
    return tuple(efforts)


def _check_lengths(lengths: Sequence[float] | Morphology) -> tuple[float, ...]:
    if isinstance(lengths, Morphology):
        return lengths.lengths
    if isinstance(lengths, str):
        raise ValueError(
            f"lengths must be a sequence of link lengths in metres; got the string {lengths!r} "
            "(parse a spec with morph.morphology.parse_spec first)"
        )
    try:
        values = tuple(float(x) for x in lengths)
    except (TypeError, ValueError):
        raise ValueError(
            f"lengths must be a sequence of positive link lengths in metres; got {lengths!r}"
        ) from None
    if not 1 <= len(values) <= MAX_LINKS:
        raise ValueError(f"a chain needs 1 to {MAX_LINKS} links; got {len(values)}")
    for i, x in enumerate(values):
        if not math.isfinite(x) or x <= 0.0:
            raise ValueError(f"link {i} length must be a positive finite number of metres; got {x}")
    return values


@functools.lru_cache(maxsize=1)
def _template() -> jinja2.Template:
    source = resources.files("urdf_templates").joinpath(TEMPLATE_NAME).read_text(encoding="utf-8")
    env = jinja2.Environment(
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
        autoescape=False,
    )
    return env.from_string(source)


def render_urdf(lengths: Sequence[float] | Morphology, *, collision: bool = True) -> str:
    """The URDF text of a planar chain (a pure function of its arguments).

    Args:
        lengths: link lengths in metres, base to tip (or a :class:`Morphology`).
        collision: whether links carry collision capsules. :mod:`morph.envs` loads them (and
            clears their collision filters: the reach task has no contacts).

    Raises:
        ValueError: for no links, more than ``MAX_LINKS``, or a non-positive or non-finite length.
    """
    values = _check_lengths(lengths)
    efforts = joint_efforts(values)
    links = []
    for i, length in enumerate(values):
        mass, axial, perp = capsule_inertia(length)
        links.append(
            {
                "parent": "base" if i == 0 else f"link{i}",
                "offset": _num(values[i - 1] if i > 0 else 0.0),
                "length": _num(length),
                "com": _num(0.5 * length),
                "radius": _num(LINK_RADIUS),
                "mass": _num(mass),
                "ixx": _num(axial),
                "iyy": _num(perp),
                "izz": _num(perp),
                "effort": _num(efforts[i]),
                "velocity": _num(JOINT_VELOCITY),
                "damping": _num(JOINT_DAMPING),
            }
        )
    # The base is a disc (a solid cylinder about z) of the links' density; it is fixed, so its
    # mass never enters the dynamics, but URDF readers expect a physical value.
    base_height = 2.0 * LINK_RADIUS
    base_mass = LINK_DENSITY * math.pi * BASE_RADIUS * BASE_RADIUS * base_height
    base_ixy = base_mass * (3.0 * BASE_RADIUS * BASE_RADIUS + base_height * base_height) / 12.0
    base_izz = 0.5 * base_mass * BASE_RADIUS * BASE_RADIUS
    tip_inertia = 0.4 * FINGERTIP_MASS * FINGERTIP_RADIUS * FINGERTIP_RADIUS  # a solid sphere
    return _template().render(
        name=f"planar_chain_{len(values)}",
        collision=collision,
        lengths=[_num(x) for x in values],
        half_pi=_num(0.5 * math.pi),
        base={
            "mass": _num(base_mass),
            "ixx": _num(base_ixy),
            "iyy": _num(base_ixy),
            "izz": _num(base_izz),
            "radius": _num(BASE_RADIUS),
            "height": _num(base_height),
        },
        links=links,
        tip={
            "offset": _num(values[-1]),
            "mass": _num(FINGERTIP_MASS),
            "inertia": _num(tip_inertia),
            "radius": _num(FINGERTIP_RADIUS),
        },
    )


def content_hash(text: str) -> str:
    """The SHA-256 hex digest of a URDF text (its cache key)."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def cache_dir() -> Path:
    """The URDF cache folder: ``$MORPH_CACHE_DIR/urdf`` if set, else ``~/.cache/morph/urdf``.

    Read at call time, never at import time.
    """
    root = os.environ.get(CACHE_ENV_VAR)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "morph"
    return base / "urdf"


def write_cached(text: str, directory: Path | None = None) -> Path:
    """Write ``text`` to ``<directory>/<sha256>.urdf`` unless it is there already.

    The file is written atomically (:func:`morph.atomic.atomic_write_bytes`), so concurrent
    processes rendering the same chain never see a partial file.

    Args:
        text: URDF text.
        directory: cache folder; defaults to :func:`cache_dir`.

    Returns:
        The path of the cached file.
    """
    folder = cache_dir() if directory is None else Path(directory)
    path = folder / f"{content_hash(text)}.urdf"
    if path.is_file():
        return path
    # a temporary file is private to its owner; the cache is for every reader
    atomic_write_bytes(path, text.encode("utf-8"), permissions=0o644)
    return path


def urdf_path(
    lengths: Sequence[float] | Morphology,
    *,
    collision: bool = True,
    directory: Path | None = None,
) -> Path:
    """Render the chain for ``lengths`` and return the path of its cached URDF file.

    Args:
        lengths: link lengths in metres, base to tip (or a :class:`Morphology`).
        collision: whether links carry collision capsules (see :func:`render_urdf`).
        directory: cache folder; defaults to :func:`cache_dir`.
    """
    return write_cached(render_urdf(lengths, collision=collision), directory)
