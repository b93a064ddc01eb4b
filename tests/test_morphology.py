"""Tests of morph.morphology: validation, presets, spec strings and samplers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from morph.morphology import (
    DEFAULT_BETA,
    DEFAULT_NOISE_U,
    MAX_LINKS,
    PAPER_ENVS,
    THETA_MAX,
    ChoiceSampler,
    L,
    Morphology,
    MorphologySampler,
    parse_env_list,
    parse_sampler,
    parse_spec,
    to_spec,
)

# The paper's table: (N, L_i in units of L, U, F).
PAPER_TABLE = {
    "env1": ((1, 1, 1, 1), False, False),
    "env2": ((1, 1.5, 0.5, 1), False, False),
    "env3": ((1, 1.5, 0.5, 1), True, True),
    "env4": ((1, 1, 1), False, False),
    "env5": ((1, 1.5, 0.5), False, False),
    "env6": ((0.3, 0.7, 0.7, 0.3), False, False),
    "env7": ((0.5, 1.2, 1.3), False, False),
    "env8": ((0.7, 1.3, 1.55, 0.45), True, False),
    "env9": ((0.5, 1.5, 1), True, True),
}


@pytest.mark.parametrize("name", sorted(PAPER_TABLE))
def test_presets_match_paper_table(name: str) -> None:
    units, has_u, has_f = PAPER_TABLE[name]
    m = PAPER_ENVS[name]
    assert m.n_links == len(units)
    assert m.lengths == pytest.approx(tuple(u * L for u in units), abs=1e-12)
    assert (m.noise_u is not None) == has_u
    assert (m.beta is not None) == has_f
    assert m.label == name


def test_nine_presets() -> None:
    assert list(PAPER_ENVS) == [f"env{i}" for i in range(1, 10)]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lengths": ()}, "at least one link"),
        ({"lengths": (0.1, 0.0)}, "link 1 length"),
        ({"lengths": (-0.1,)}, "positive"),
        ({"lengths": (math.nan,)}, "positive finite"),
        ({"lengths": (math.inf,)}, "positive finite"),
        ({"lengths": (0.1,) * (MAX_LINKS + 1)}, f"at most {MAX_LINKS}"),
        ({"lengths": (0.1,), "noise_u": (0.02, -0.01)}, "E_lo <= E_hi"),
        ({"lengths": (0.1,), "beta": 1.0 / (2 * THETA_MAX)}, "non-monotone"),
        ({"lengths": (0.1,), "beta": -3.0}, "non-monotone"),
    ],
)
def test_validation(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Morphology(**kwargs)


def test_max_links_is_at_least_16() -> None:
    assert MAX_LINKS >= 16
    Morphology((0.1,) * MAX_LINKS)


def test_f_is_monotone_for_accepted_beta() -> None:
    m = Morphology((0.1,), beta=2.4)
    theta = np.linspace(-THETA_MAX, THETA_MAX, 1001)
    assert np.all(np.diff(m.realised_delta(theta)) > 0)


def test_realised_delta() -> None:
    m = Morphology((0.1,), noise_u=DEFAULT_NOISE_U, beta=DEFAULT_BETA)
    assert m.realised_delta(np.array([0.2]), 0.01)[0] == pytest.approx(
        0.2 - DEFAULT_BETA * 0.04 + 0.01
    )
    clean = Morphology((0.1,))
    assert clean.realised_delta(np.array([0.2]), 0.5)[0] == pytest.approx(0.2)


@pytest.mark.parametrize(
    "m",
    [
        *PAPER_ENVS.values(),
        Morphology((0.3, 0.123456789, 1e-3)),
        Morphology((0.2,) * 16, noise_u=(-0.03, 0.0), beta=-1.25),
        Morphology((0.1,), noise_u=(0.0, 0.0)),
    ],
)
def test_spec_round_trip(m: Morphology) -> None:
    assert parse_spec(to_spec(m)) == m


def test_spec_examples() -> None:
    assert parse_spec("1-1.5-0.5-1+U+F") == PAPER_ENVS["env3"]
    assert parse_spec("1-1-1") == PAPER_ENVS["env4"]
    assert parse_spec("2-1+F=1.5") == Morphology((0.5, 0.25), beta=1.5)
    assert parse_spec("1+U=-0.02:0.01").noise_u == (-0.02, 0.01)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("env10", "unknown preset"),
        ("", "empty"),
        ("1-x-2", "not numbers"),
        ("1--2", "not numbers"),
        ("1-1+Q", "unknown or repeated flag"),
        ("1-1+U+U", "unknown or repeated flag"),
        ("1-1+U=0.1", "E_lo:E_hi"),
        ("1-0", "positive"),
        ("1+F=9", "non-monotone"),
    ],
)
def test_bad_specs_list_what_is_valid(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as err:
        parse_spec(spec)
    assert "env1" in str(err.value) and "units of L" in str(err.value)


def test_sampler_is_reproducible_and_in_range() -> None:
    sampler = MorphologySampler(n_links=(2, 5), length_range=(0.5, 1.5), noise_prob=0.5)
    a, b = sampler.stream(7, 50), sampler.stream(7, 50)
    assert a == b
    assert a != sampler.stream(8, 50)
    assert {m.n_links for m in a} == {2, 3, 4, 5}
    for m in a:
        assert all(0.5 * L <= x <= 1.5 * L for x in m.lengths)
    assert any(m.noisy for m in a) and not all(m.noisy for m in a)


def test_choice_sampler() -> None:
    sampler = parse_sampler("choice:env1/env2/env3/env4/env5")
    assert isinstance(sampler, ChoiceSampler)
    rng = np.random.default_rng(0)
    drawn = {sampler.sample(rng).label for _ in range(200)}
    assert drawn == {"env1", "env2", "env3", "env4", "env5"}
    assert sampler.max_links == 4


def test_parse_sampler_fields_and_errors() -> None:
    s = parse_sampler("random:n=3-6:len=0.8-1.2:noise=0")
    assert s == MorphologySampler(n_links=(3, 6), length_range=(0.8, 1.2), noise_prob=0.0)
    with pytest.raises(ValueError, match="random:n=LO-HI"):
        parse_sampler("random:x=1")
    with pytest.raises(ValueError, match="n_links"):
        parse_sampler("random:n=0-3")


def test_parse_env_list() -> None:
    assert parse_env_list("env2,env4") == [PAPER_ENVS["env2"], PAPER_ENVS["env4"]]
    assert isinstance(parse_env_list("random"), MorphologySampler)
    with pytest.raises(ValueError, match="stand alone"):
        parse_env_list("random,env1")
    with pytest.raises(ValueError, match="no morphology"):
        parse_env_list(" , ")
