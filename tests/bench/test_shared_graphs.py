"""Tests of morph.bench.shared_graphs: the warning for fused agents that share a process."""

from __future__ import annotations

import dataclasses

from morph.backbones import get_backbone
from morph.bench.shared_graphs import fused_graph_warning
from morph.bench.train.cases import Case


def test_a_fused_sparse_gnn_beside_another_fused_case_is_named() -> None:
    gnn = get_backbone("gnn").presets["default"]
    sparse = dataclasses.replace(gnn, graph="sparse")
    gru = get_backbone("gru").presets["default"]
    warning = fused_graph_warning([("gru", gru, True), ("gnn sparse", sparse, True)])
    assert warning is not None and warning.startswith("warning: gnn sparse: ")
    # alone, eager, or beside only static shapes: nothing to warn about
    assert fused_graph_warning([("gnn sparse", sparse, True)]) is None
    assert fused_graph_warning([("gru", gru, True), ("gnn sparse", sparse, False)]) is None
    assert fused_graph_warning([("gru", gru, True), ("gnn", gnn, True)]) is None


def test_a_bench_train_row_resolves_its_network_config() -> None:
    row = Case.of("gnn:graph=sparse:hidden=16", compile=True, fused=True)
    config = row.backbone_config()
    assert (config.graph, config.hidden, config.static_shapes) == ("sparse", 16, False)
    assert Case.of("gnn").backbone_config() == get_backbone("gnn").presets["default"]
