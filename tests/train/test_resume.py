"""Tests of morph.train.resume's network pins: a resumed run rebuilds the networks it was built
with, whatever its preset says today (the training round trip is in test_train.py)."""

from __future__ import annotations

import dataclasses

import pytest
import yaml

from morph.backbones import get_backbone
from morph.config import TrainConfig
from morph.train.resume import with_recorded_networks, yaml_scalar


@pytest.mark.parametrize("value", [1e-05, 0.25, float("inf"), True, None, 3, "auto", "true", "x"])
def test_a_pin_reads_back_as_the_value_it_pins(value: object) -> None:
    assert yaml.safe_load(yaml_scalar(value)) == value


def test_recorded_fields_of_every_type_are_pinned_and_nothing_else() -> None:
    config = TrainConfig(backbone="transformer")
    recorded = dataclasses.asdict(config.backbone_config())
    assert with_recorded_networks(config, recorded) == config  # the preset as it was: no pins
    recorded.update(dropout=1e-05, layers=2)
    pinned = with_recorded_networks(config, recorded)
    assert dict(pinned.derived) == {"backbone.dropout": "1.0e-05", "backbone.layers": "2"}
    built = pinned.backbone_config()
    assert (built.dropout, built.layers) == (1e-05, 2)
    gnn = TrainConfig(backbone="gnn")
    old = {k: v for k, v in dataclasses.asdict(gnn.backbone_config()).items() if k != "graph"}
    assert with_recorded_networks(gnn, old).backbone_config().graph == "sparse"  # before the field
    assert with_recorded_networks(gnn, None) == gnn  # a checkpoint without a recorded config
    assert get_backbone("gnn").presets["default"].graph == "dense"
