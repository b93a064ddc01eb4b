"""Words for figures and captions: experiment, stage and morphology names, seed counts.

File names keep the ids runs wrote (``a_transfer_2+4_to_3``); what a reader sees is a title
(``Transfer 2+4 → 3 links``). Ids without an entry in :data:`EXPERIMENT_TITLES` or
:data:`STAGE_WORDS` are turned into words by rule (underscores and dashes to spaces, a leading
``x_`` letter dropped, ``transfer_A_to_B`` read as ``Transfer A → B links``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

ARROW: str = "\u2192"
"""The arrow of transfer titles."""

EXPERIMENT_TITLES: Mapping[str, str] = {
    "a_transfer_2+4_to_3": f"Transfer 2+4 {ARROW} 3 links",
    "b_transfer_3_to_4": f"Transfer 3 {ARROW} 4 links",
    "c_sample_complexity": "Sample complexity, pretrained vs from scratch",
    "d_domain_randomisation": "Domain randomisation over env1\u2013env5",
    "e_backbones": "Backbone ablation",
    "f_learning_env4": "Learning env4 from scratch",
    "g_time_to_result": "Time to result on env4",
    "h_extrapolation": "Extrapolation beyond the training arms",
}
"""Titles of the experiments of ``baselines/``, by the ``experiment`` tag."""

STAGE_WORDS: Mapping[str, str] = {
    "pretrain": "pretraining",
    "finetune": "fine-tuning",
    "train": "training",
}
"""Stages in words, by the ``stage`` tag (``finetune-4link`` reads as ``fine-tuning``)."""

INTERVAL_IQR: str = "25\u201375 % of seeds"
"""How figures name the interquartile range over seeds."""


def experiment_title(experiment: object) -> str:
    """``Transfer 2+4 → 3 links`` for ``a_transfer_2+4_to_3``; other ids by rule."""
    name = str(experiment)
    if name in EXPERIMENT_TITLES:
        return EXPERIMENT_TITLES[name]
    name = re.sub(r"^[a-z]_", "", name)
    m = re.fullmatch(r"transfer_(.+)_to_(.+)", name)
    if m:
        return f"Transfer {m[1]} {ARROW} {m[2]} links"
    words = re.sub(r"[_]+", " ", name).strip()
    return words[:1].upper() + words[1:]


def stage_words(stage: object) -> str:
    """``fine-tuning`` for ``finetune`` (and ``finetune-4link``); other ids by rule."""
    name = str(stage)
    base = re.sub(r"-\d+link$", "", name)
    if base in STAGE_WORDS:
        return STAGE_WORDS[base]
    return re.sub(r"[_-]+", " ", name).strip()


def morphology_words(name: object, join: str = " ") -> str:
    """``env4 (3 links)``: the label with its link count (``join`` between); a sampler or
    unknown name unchanged."""
    from morph.morphology import parse_spec

    label = str(name)
    try:
        n = parse_spec(label).n_links
    except ValueError:
        return label
    return f"{label}{join}({n} link{'s' if n != 1 else ''})"


def panel_title(stage: object, target: object) -> str:
    """``fine-tuning on env4 (3 links)``."""
    return f"{stage_words(stage)} on {morphology_words(target)}"


def n_seeds(counts: Iterable[int]) -> str:
    """``n = 3 seeds``, ``n = 1 seed``, or ``n = 1\u20133 seeds`` where the counts differ."""
    values = sorted({int(c) for c in counts})
    if not values:
        return "n = 0 seeds"
    lo, hi = values[0], values[-1]
    if lo == hi:
        return f"n = {lo} seed{'s' if lo != 1 else ''}"
    return f"n = {lo}\u2013{hi} seeds"


def percent(fraction: float) -> str:
    """``90 %`` for 0.9."""
    return f"{100 * fraction:g} %"


def steps(value: float) -> str:
    """``12,000``."""
    return f"{value:,.0f}"
