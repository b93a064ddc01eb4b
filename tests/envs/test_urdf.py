"""Tests of morph.envs.urdf: the chain template, its physics values, and the content-hash cache."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
import pytest

from morph.envs import urdf
from morph.envs.urdf import (
    FINGERTIP_MASS,
    LINK_DENSITY,
    LINK_RADIUS,
    SERVO_ACCEL,
    cache_dir,
    capsule_inertia,
    content_hash,
    joint_efforts,
    render_urdf,
    urdf_path,
)
from morph.morphology import MAX_LINKS, PAPER_ENVS, L, Morphology


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "urdf"


def _lengths(n: int) -> tuple[float, ...]:
    return tuple(L * (0.5 + 0.1 * i) for i in range(n))


@pytest.mark.parametrize("n", range(1, MAX_LINKS + 1))
def test_renders_a_planar_chain_for_every_link_count(n: int) -> None:
    lengths = _lengths(n)
    root = ET.fromstring(render_urdf(lengths))
    joints = root.findall("joint")
    revolute = [j for j in joints if j.get("type") == "continuous"]
    fixed = [j for j in joints if j.get("type") == "fixed"]
    assert len(revolute) == n and len(fixed) == 1
    assert [link.get("name") for link in root.findall("link")] == [
        "base",
        *(f"link{i}" for i in range(1, n + 1)),
        "fingertip",
    ]
    for i, joint in enumerate(revolute):
        assert joint.find("axis").get("xyz") == "0 0 1"
        offset = float(joint.find("origin").get("xyz").split()[0])
        assert offset == (0.0 if i == 0 else lengths[i - 1])
        assert float(joint.find("limit").get("effort")) > 0.0
        assert float(joint.find("dynamics").get("damping")) > 0.0
    tip_offset = float(fixed[0].find("origin").get("xyz").split()[0])
    assert tip_offset == lengths[-1]
    for i, link in enumerate(root.findall("link")[1:-1]):
        mass = float(link.find("inertial/mass").get("value"))
        assert mass == pytest.approx(capsule_inertia(lengths[i])[0])


def test_rendering_is_deterministic_and_hash_tracks_content() -> None:
    a = render_urdf(PAPER_ENVS["env2"])
    assert (
        a
        == render_urdf(PAPER_ENVS["env2"].lengths)
        == render_urdf(list(PAPER_ENVS["env2"].lengths))
    )
    assert content_hash(a) == content_hash(render_urdf(PAPER_ENVS["env2"]))
    assert len(content_hash(a)) == 64
    assert content_hash(a) != content_hash(render_urdf(PAPER_ENVS["env1"]))
    assert content_hash(a) != content_hash(render_urdf(PAPER_ENVS["env2"], collision=False))
    assert "<collision>" not in render_urdf(PAPER_ENVS["env2"], collision=False)


def test_cache_is_written_once_atomically_and_hit_after(
    _isolated_cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert cache_dir() == _isolated_cache  # read from $MORPH_CACHE_DIR at call time
    first = urdf_path(PAPER_ENVS["env5"])
    assert first.parent == _isolated_cache
    assert first.name == f"{content_hash(render_urdf(PAPER_ENVS['env5']))}.urdf"
    assert first.read_text(encoding="utf-8") == render_urdf(PAPER_ENVS["env5"])
    assert sorted(os.listdir(_isolated_cache)) == [first.name]  # no temporary files left
    assert first.stat().st_mode & 0o777 == 0o644

    writes: list[Path] = []
    real_write = urdf.atomic_write_bytes

    def counting_write(path: Path, data: bytes, **kwargs: Any) -> None:
        writes.append(path)
        real_write(path, data, **kwargs)

    monkeypatch.setattr(urdf, "atomic_write_bytes", counting_write)
    assert urdf_path(PAPER_ENVS["env5"]) == first
    assert writes == []  # the second call is a cache hit
    urdf_path(PAPER_ENVS["env4"])
    assert len(writes) == 1


def test_cache_dir_defaults_to_the_home_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("MORPH_CACHE_DIR")
    assert cache_dir() == Path.home() / ".cache" / "morph" / "urdf"


@pytest.mark.parametrize("n", [1, 2, 7, 16])
def test_loads_in_pybullet_with_the_rendered_physics(n: int, tmp_path: Path) -> None:
    lengths = _lengths(n)
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(urdf_path(lengths, directory=tmp_path)),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        assert p.getNumJoints(body, physicsClientId=client) == n + 1
        efforts = joint_efforts(lengths)
        for i in range(n):
            info = p.getJointInfo(body, i, physicsClientId=client)
            assert info[2] == p.JOINT_REVOLUTE
            assert info[13] == (0.0, 0.0, 1.0)  # axis
            assert info[10] == pytest.approx(efforts[i])  # max force
            mass, _, local_inertia = p.getDynamicsInfo(body, i, physicsClientId=client)[:3]
            expected_mass, axial, perp = capsule_inertia(lengths[i])
            assert mass == pytest.approx(expected_mass)
            assert local_inertia == pytest.approx((axial, perp, perp))
        tip = p.getJointInfo(body, n, physicsClientId=client)
        assert tip[2] == p.JOINT_FIXED and tip[12].decode() == "fingertip"
        assert p.getDynamicsInfo(body, n, physicsClientId=client)[0] == pytest.approx(
            FINGERTIP_MASS
        )
    finally:
        p.disconnect(physicsClientId=client)


def test_capsule_inertia_matches_numerical_integration() -> None:
    length, radius = 0.3, 0.05
    rng = np.random.default_rng(0)
    half = 0.5 * length + radius
    pts = rng.uniform([-half, -radius, -radius], [half, radius, radius], size=(400_000, 3))
    x = np.clip(np.abs(pts[:, 0]) - 0.5 * length, 0.0, None)  # distance beyond the cylinder
    inside = x**2 + pts[:, 1] ** 2 + pts[:, 2] ** 2 <= radius**2
    box = (2 * half) * (2 * radius) ** 2
    dm = LINK_DENSITY * box / len(pts)
    mass = dm * inside.sum()
    axial = dm * (pts[inside, 1] ** 2 + pts[inside, 2] ** 2).sum()
    perp = dm * (pts[inside, 0] ** 2 + pts[inside, 2] ** 2).sum()
    m, a, q = capsule_inertia(length, radius)
    assert m == pytest.approx(mass, rel=0.01)
    assert a == pytest.approx(axial, rel=0.01)
    assert q == pytest.approx(perp, rel=0.01)
    # A thin capsule is a rod: m l^2 / 12.
    m_rod, _, perp_rod = capsule_inertia(1.0, 1e-4)
    assert perp_rod == pytest.approx(m_rod / 12.0, rel=1e-3)


def test_joint_efforts_are_sized_for_the_stretched_distal_load() -> None:
    lengths = PAPER_ENVS["env8"].lengths
    efforts = joint_efforts(lengths)
    assert all(a > b for a, b in zip(efforts, efforts[1:], strict=False))
    mass, _, perp = capsule_inertia(lengths[-1])
    last = perp + mass * (0.5 * lengths[-1]) ** 2 + FINGERTIP_MASS * lengths[-1] ** 2
    assert efforts[-1] == pytest.approx(SERVO_ACCEL * last)
    assert LINK_RADIUS > 0.0


@pytest.mark.parametrize(
    "bad",
    [(), (0.25, -0.1), (0.25, math.nan), (math.inf,), (0.1,) * (MAX_LINKS + 1), "1-1-1", ("a",)],
)
def test_bad_lengths_raise_value_error(bad: object) -> None:
    with pytest.raises(ValueError, match="length|links|sequence"):
        render_urdf(bad)  # type: ignore[arg-type]


def test_accepts_a_morphology() -> None:
    m = Morphology((0.1, 0.2), noise_u=(-0.01, 0.02))
    assert render_urdf(m) == render_urdf((0.1, 0.2))  # noise is not part of the robot
