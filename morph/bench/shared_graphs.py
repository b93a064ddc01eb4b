"""A warning for benchmarks that hold several compiled fused agents in one process.

Every agent's fused step (:mod:`morph.sac.fused`) runs the same Python functions, so
``torch.compile`` keeps their compiled graphs on the same code objects. A network whose shapes
depend on the data (a backbone config whose ``static_shapes`` is False, e.g. the ``gnn``'s sparse
graph) breaks the graph inside ``torch.func.grad``, and in a process that holds such an agent the
other agents' fused steps were measured to run several times slower (``docs/benchmarks.md``,
round 6). A training run holds one agent, so only benchmarks that compare agents meet this.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def fused_graph_warning(cases: Sequence[tuple[str, Any, bool]]) -> str | None:
    """The warning for ``cases`` (label, backbone config, whether its update is compiled and
    fused), or None: where a compiled fused case has data-dependent shapes and another compiled
    fused case shares its process."""
    fused = [(label, config) for label, config, compiled_fused in cases if compiled_fused]
    dynamic = [label for label, config in fused if not getattr(config, "static_shapes", True)]
    if not dynamic or len(fused) < 2:
        return None
    return (
        f"warning: {', '.join(dynamic)}: a compiled fused step over data-dependent shapes breaks "
        "its graph and slows the other compiled fused cases of this process; time it in a run "
        "of its own (docs/benchmarks.md, round 6)"
    )


__all__ = ["fused_graph_warning"]
