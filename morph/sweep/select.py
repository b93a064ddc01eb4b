"""``--where KEY=VALUE``: run part of a sweep, and the runs that part needs.

Every run of a sweep carries tags (``experiment``, ``stage``, ``condition``, ``backbone``,
``seed``, ``size`` and the YAML's own). A selection keeps the runs whose tags match every key given
(several values of one key: any of them) and adds, transitively, the runs they start from
(``init_from`` a run of the sweep), so that a fine-tune selected alone brings its pretraining.
The other runs stay in the sweep's index as they are on disk; nothing of theirs is run or removed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from morph.sweep.schema import Sweep


def parse_where(items: Iterable[str]) -> dict[str, frozenset[str]]:
    """``["backbone=gru", "backbone=mlp", "seed=0"]`` -> ``{backbone: {gru, mlp}, seed: {0}}``."""
    where: dict[str, set[str]] = {}
    for item in items:
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise ValueError(
                f"--where takes KEY=VALUE (a run tag, e.g. backbone=gru); got {item!r}"
            )
        where.setdefault(key, set()).add(value)
    return {k: frozenset(v) for k, v in where.items()}


def select(sweep: Sweep, where: Mapping[str, frozenset[str]]) -> frozenset[str]:
    """The run ids of ``sweep`` that ``where`` selects, with every run they start from.

    Raises:
        ValueError: a key no run is tagged with, or a selection that matches no run; the message
            lists the tag keys, or the values each key takes in this sweep.
    """
    keys = sorted({k for run in sweep.runs for k in run.tags})
    unknown = sorted(set(where) - set(keys))
    if unknown:
        raise ValueError(
            f"--where: no run of {sweep.name} is tagged {', '.join(unknown)}; tags: {', '.join(keys)}"
        )
    chosen = {
        run.run_id
        for run in sweep.runs
        if all(run.tags.get(k) in values for k, values in where.items())
    }
    if not chosen:
        seen = {k: sorted({str(r.tags[k]) for r in sweep.runs if k in r.tags}) for k in where}
        shown = "; ".join(f"{k}: {', '.join(v)}" for k, v in seen.items())
        raise ValueError(f"--where matches no run of {sweep.name} (size {sweep.size}); {shown}")
    by_id = sweep.by_id()
    todo = list(chosen)
    while todo:
        spec = by_id[todo.pop()]
        if spec.init_kind == "run" and spec.init_from and spec.init_from not in chosen:
            chosen.add(spec.init_from)
            todo.append(spec.init_from)
    return frozenset(chosen)
