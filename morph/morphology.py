"""Arm morphologies: link lengths and the paper's joint-noise model, as frozen data.

A :class:`Morphology` describes one planar arm: its link lengths in metres, base to tip, and the
optional joint-noise model of the seed paper (Rec-SAC, "Domain Randomization"). When the agent asks
a joint for an angular perturbation ``theta`` (radians, ``|theta| <= THETA_MAX``) the servo target
becomes ``current + F(theta) + U`` where

* ``F(theta) = theta - beta * theta**2`` (the quadratic term, on when ``beta`` is set), and
* ``U ~ Uniform[E_lo, E_hi]`` (the additive term, on when ``noise_u`` is set), drawn per joint and
  per step from the env's seeded generator.

Chosen constants (the paper gives none):

* ``L = 0.25`` m, the unit of the paper's table (``L_i = 1.5 L`` ...). A power of two, so lengths
  written in units of ``L`` convert to metres and back exactly; a 4-link arm of ``L`` links reaches
  1 m, so link tokens are O(1) without rescaling.
* ``THETA_MAX = 0.2`` rad per control step: the action range. At the 60 Hz control rate of
  :mod:`morph.envs` this is 12 rad/s, enough to cross the workspace in well under a second.
* ``E_lo, E_hi = -0.01, 0.02`` rad: a biased drift (mean +0.005 rad/step) the agent must cancel,
  with a random part (std 0.0087 rad) small enough that a closed-loop controller can still keep the
  fingertip inside the goal square for 50 consecutive steps.
* ``beta = 1.0`` rad^-1: at ``theta = +THETA_MAX`` the joint moves 20 % less than asked
  (0.16 rad) and at ``-THETA_MAX`` 20 % more (-0.24 rad). F is monotone on the action range iff
  ``|beta| < 1 / (2 * THETA_MAX) = 2.5``; larger values are rejected.

Spec strings (for the command line) are either a preset name (``env1`` ... ``env9``) or lengths in
units of ``L`` joined by ``-`` with optional noise flags: ``1-1.5-0.5-1+U+F``. Non-default noise
parameters are written ``+U=-0.01:0.02`` and ``+F=1.5``. ``parse_spec(to_spec(m)) == m`` for every
valid ``m``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

L: float = 0.25
"""Base link length of the paper's table, in metres."""

THETA_MAX: float = 0.2
"""Largest angular perturbation per control step, in radians (the action range)."""

MAX_LINKS: int = 16
"""Largest supported number of links."""

DEFAULT_NOISE_U: tuple[float, float] = (-0.01, 0.02)
"""Default ``(E_lo, E_hi)`` of the additive uniform joint noise, in radians."""

DEFAULT_BETA: float = 1.0
"""Default coefficient of the quadratic term ``F(theta) = theta - beta * theta**2``."""


@dataclass(frozen=True)
class Morphology:
    """One planar arm.

    Attributes:
        lengths: link lengths in metres, base to tip.
        noise_u: ``(E_lo, E_hi)`` of the additive uniform noise ``U`` in radians, or ``None``.
        beta: coefficient of ``F(theta) = theta - beta * theta**2``, or ``None`` for ``F = id``.
    """

    lengths: tuple[float, ...]
    noise_u: tuple[float, float] | None = None
    beta: float | None = None

    def __post_init__(self) -> None:
        lengths = tuple(float(x) for x in self.lengths)
        if not lengths:
            raise ValueError("Morphology needs at least one link; got lengths=()")
        if len(lengths) > MAX_LINKS:
            raise ValueError(f"at most {MAX_LINKS} links are supported; got {len(lengths)}")
        for i, x in enumerate(lengths):
            if not math.isfinite(x) or x <= 0.0:
                raise ValueError(
                    f"link {i} length must be a positive finite number of metres; got {x}"
                )
        object.__setattr__(self, "lengths", lengths)
        if self.noise_u is not None:
            lo, hi = (float(v) for v in self.noise_u)
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ValueError(f"noise_u must be finite (E_lo, E_hi); got {self.noise_u}")
            if lo > hi:
                raise ValueError(f"noise_u needs E_lo <= E_hi; got E_lo={lo} > E_hi={hi}")
            object.__setattr__(self, "noise_u", (lo, hi))
        if self.beta is not None:
            beta = float(self.beta)
            limit = 1.0 / (2.0 * THETA_MAX)
            if not math.isfinite(beta) or abs(beta) >= limit:
                raise ValueError(
                    f"beta={beta} makes F(theta) = theta - beta*theta^2 non-monotone on the action "
                    f"range [-{THETA_MAX}, {THETA_MAX}]; need |beta| < {limit}"
                )
            object.__setattr__(self, "beta", beta)

    @property
    def n_links(self) -> int:
        """Number of links (and joints)."""
        return len(self.lengths)

    @property
    def reach(self) -> float:
        """Largest fingertip distance from the base joint, in metres."""
        return float(sum(self.lengths))

    @property
    def inner_reach(self) -> float:
        """Smallest fingertip distance from the base joint the arm can realise, in metres."""
        return max(0.0, 2.0 * max(self.lengths) - self.reach)

    @property
    def noisy(self) -> bool:
        """Whether any part of the joint-noise model is on."""
        return self.noise_u is not None or self.beta is not None

    @property
    def label(self) -> str:
        """The preset name if this arm is a paper preset, else its spec string."""
        for name, preset in PAPER_ENVS.items():
            if preset == self:
                return name
        return to_spec(self)

    def realised_delta(self, theta: np.ndarray, u: np.ndarray | float = 0.0) -> np.ndarray:
        """The servo-target increment ``F(theta) + U`` for requested perturbations ``theta``.

        Args:
            theta: requested perturbations in radians, any shape.
            u: the additive noise sample (ignored unless ``noise_u`` is set).
        """
        theta = np.asarray(theta, dtype=np.float64)
        delta = theta - self.beta * theta * theta if self.beta is not None else theta.copy()
        if self.noise_u is not None:
            delta = delta + u
        return delta


def _lengths(*units: float) -> tuple[float, ...]:
    return tuple(u * L for u in units)


# The paper's Table "Environments considered to evaluate domain randomization".
PAPER_ENVS: Mapping[str, Morphology] = MappingProxyType(
    {
        "env1": Morphology(_lengths(1, 1, 1, 1)),
        "env2": Morphology(_lengths(1, 1.5, 0.5, 1)),
        "env3": Morphology(_lengths(1, 1.5, 0.5, 1), noise_u=DEFAULT_NOISE_U, beta=DEFAULT_BETA),
        "env4": Morphology(_lengths(1, 1, 1)),
        "env5": Morphology(_lengths(1, 1.5, 0.5)),
        "env6": Morphology(_lengths(0.3, 0.7, 0.7, 0.3)),
        "env7": Morphology(_lengths(0.5, 1.2, 1.3)),
        "env8": Morphology(_lengths(0.7, 1.3, 1.55, 0.45), noise_u=DEFAULT_NOISE_U),
        "env9": Morphology(_lengths(0.5, 1.5, 1), noise_u=DEFAULT_NOISE_U, beta=DEFAULT_BETA),
    }
)
"""Presets ``env1`` ... ``env9``: N, L_i, U and F exactly as in the paper's environment table."""

_SPEC_HELP = (
    "a preset name ({presets}) or link lengths in units of L={L} m joined by '-' with optional "
    "noise flags, e.g. '1-1.5-0.5-1+U+F', '1-1-1+U=-0.01:0.02', '2-1+F=1.5'"
)


def _spec_error(spec: str, why: str) -> ValueError:
    help_ = _SPEC_HELP.format(presets=", ".join(PAPER_ENVS), L=L)
    return ValueError(f"invalid morphology spec {spec!r}: {why}; expected {help_}")


def _fmt(x: float) -> str:
    return repr(float(x))


def to_spec(morphology: Morphology) -> str:
    """The compact spec string of ``morphology`` (lengths in units of L, plus noise flags)."""
    parts = ["-".join(_fmt(x / L) for x in morphology.lengths)]
    if morphology.noise_u is not None:
        lo, hi = morphology.noise_u
        parts.append("U" if (lo, hi) == DEFAULT_NOISE_U else f"U={_fmt(lo)}:{_fmt(hi)}")
    if morphology.beta is not None:
        beta = morphology.beta
        parts.append("F" if beta == DEFAULT_BETA else f"F={_fmt(beta)}")
    return "+".join(parts)


_NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"  # unsigned: '-' separates lengths
_LENGTHS_RE = re.compile(rf"^{_NUMBER}(?:-{_NUMBER})*$")


def _parse_float(spec: str, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise _spec_error(spec, f"{what} {text!r} is not a number") from None
    return value


def parse_spec(spec: str | Morphology) -> Morphology:
    """Parse a preset name or a spec string into a :class:`Morphology` (instances pass through).

    Raises:
        ValueError: for an unknown preset or a malformed spec, listing what is valid.
    """
    if isinstance(spec, Morphology):
        return spec
    if not isinstance(spec, str):
        raise TypeError(
            f"morphology must be a spec string or a Morphology; got {type(spec).__name__}"
        )
    text = spec.strip()
    if text in PAPER_ENVS:
        return PAPER_ENVS[text]
    if not text:
        raise _spec_error(spec, "it is empty")
    head, *flags = text.split("+")
    if not _LENGTHS_RE.match(head):
        if re.match(r"^[A-Za-z]", head):
            raise _spec_error(spec, f"unknown preset {head!r}")
        raise _spec_error(spec, f"lengths {head!r} are not numbers joined by '-'")
    units = [_parse_float(spec, t, "length") for t in head.split("-")]
    noise_u: tuple[float, float] | None = None
    beta: float | None = None
    for flag in flags:
        name, eq, value = flag.partition("=")
        if name == "U" and noise_u is None:
            if not eq:
                noise_u = DEFAULT_NOISE_U
            else:
                lo, colon, hi = value.partition(":")
                if not colon:
                    raise _spec_error(spec, f"U needs 'E_lo:E_hi', got {value!r}")
                noise_u = (_parse_float(spec, lo, "E_lo"), _parse_float(spec, hi, "E_hi"))
        elif name == "F" and beta is None:
            beta = _parse_float(spec, value, "beta") if eq else DEFAULT_BETA
        else:
            raise _spec_error(spec, f"unknown or repeated flag {flag!r} (flags are U and F)")
    try:
        return Morphology(tuple(u * L for u in units), noise_u=noise_u, beta=beta)
    except ValueError as err:
        raise _spec_error(spec, str(err)) from None


@dataclass(frozen=True)
class MorphologySampler:
    """Random arms for domain randomisation.

    Each draw picks ``N`` uniformly in ``n_links``, each length uniformly in ``length_range``
    (units of L), and switches the whole noise model on with probability ``noise_prob``. The
    sequence of :meth:`stream` is a pure function of its seed.

    Attributes:
        n_links: inclusive range ``(N_min, N_max)`` of link counts.
        length_range: range ``(lo, hi)`` of link lengths in units of L.
        noise_prob: probability that a drawn arm has the U and F noise terms.
    """

    n_links: tuple[int, int] = (2, 4)
    length_range: tuple[float, float] = (0.5, 1.5)
    noise_prob: float = 0.5

    def __post_init__(self) -> None:
        lo, hi = self.n_links
        if not (1 <= lo <= hi <= MAX_LINKS):
            raise ValueError(
                f"n_links must satisfy 1 <= lo <= hi <= {MAX_LINKS}; got {self.n_links}"
            )
        a, b = self.length_range
        if not (math.isfinite(a) and math.isfinite(b) and 0.0 < a <= b):
            raise ValueError(f"length_range must satisfy 0 < lo <= hi; got {self.length_range}")
        if not 0.0 <= self.noise_prob <= 1.0:
            raise ValueError(f"noise_prob must lie in [0, 1]; got {self.noise_prob}")

    @property
    def max_links(self) -> int:
        """The largest link count this sampler can draw."""
        return self.n_links[1]

    def sample(self, rng: np.random.Generator) -> Morphology:
        """Draw one arm using ``rng``."""
        n = int(rng.integers(self.n_links[0], self.n_links[1] + 1))
        units = rng.uniform(self.length_range[0], self.length_range[1], size=n)
        noisy = bool(rng.random() < self.noise_prob)
        return Morphology(
            tuple(float(u) * L for u in units),
            noise_u=DEFAULT_NOISE_U if noisy else None,
            beta=DEFAULT_BETA if noisy else None,
        )

    def stream(self, seed: int, count: int) -> list[Morphology]:
        """The first ``count`` arms of the sequence seeded by ``seed``."""
        rng = np.random.default_rng(seed)
        return [self.sample(rng) for _ in range(count)]


@dataclass(frozen=True)
class ChoiceSampler:
    """Uniform choice among fixed arms, e.g. the paper's randomisation over ``env1`` ... ``env5``.

    Attributes:
        choices: the arms to choose from.
    """

    choices: tuple[Morphology, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if not self.choices:
            raise ValueError("ChoiceSampler needs at least one morphology")

    @property
    def max_links(self) -> int:
        """The largest link count among the choices."""
        return max(m.n_links for m in self.choices)

    def sample(self, rng: np.random.Generator) -> Morphology:
        """Draw one arm using ``rng``."""
        return self.choices[int(rng.integers(len(self.choices)))]


Sampler = MorphologySampler | ChoiceSampler

_RANDOM_HELP = (
    "'random' or 'random:n=LO-HI:len=LO-HI:noise=P' (link count, lengths in units of L, "
    "probability of the noise model), or 'choice:SPEC/SPEC/...'"
)


def parse_sampler(spec: str) -> Sampler:
    """Parse ``random[:n=2-4:len=0.5-1.5:noise=0.5]`` or ``choice:env1/env2/...`` into a sampler."""
    text = spec.strip()
    if text.startswith("choice:"):
        items = [s for s in text[len("choice:") :].split("/") if s]
        if not items:
            raise ValueError(f"invalid sampler spec {spec!r}: no choices; expected {_RANDOM_HELP}")
        return ChoiceSampler(tuple(parse_spec(s) for s in items))
    head, *fields = text.split(":")
    if head != "random":
        raise ValueError(f"invalid sampler spec {spec!r}; expected {_RANDOM_HELP}")
    kwargs: dict[str, object] = {}
    try:
        for item in fields:
            key, _, value = item.partition("=")
            if key == "n":
                lo, _, hi = value.partition("-")
                kwargs["n_links"] = (int(lo), int(hi or lo))
            elif key == "len":
                lo, _, hi = value.partition("-")
                kwargs["length_range"] = (float(lo), float(hi or lo))
            elif key == "noise":
                kwargs["noise_prob"] = float(value)
            else:
                raise ValueError(f"unknown field {key!r}")
        return MorphologySampler(**kwargs)  # type: ignore[arg-type]
    except ValueError as err:
        raise ValueError(f"invalid sampler spec {spec!r}: {err}; expected {_RANDOM_HELP}") from None


def is_sampler_spec(spec: str) -> bool:
    """Whether ``spec`` names a sampler rather than one arm."""
    s = spec.strip()
    return s == "random" or s.startswith("random:") or s.startswith("choice:")


def parse_env_list(text: str | Sequence[str]) -> list[Morphology] | Sampler:
    """Parse a comma-separated ``--envs`` value: arms (``env2,1-1-1+U``) or one sampler spec."""
    items = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    if not items:
        raise ValueError("no morphology given; expected a comma-separated list of specs")
    samplers = [s for s in items if is_sampler_spec(s)]
    if samplers:
        if len(items) != 1:
            raise ValueError(f"a sampler spec must stand alone in the list; got {items}")
        return parse_sampler(samplers[0])
    return [parse_spec(s) for s in items]
