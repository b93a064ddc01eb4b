"""The backbone registry: lazy ``"module:Class"`` entries, names without imports."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from morph.backbones import BACKBONES, BackboneRegistry, get_backbone, get_preset, resolve_preset
from morph.backbones.mlp import MLPBackbone


def test_path_entries_resolve_to_the_class_once() -> None:
    registry = BackboneRegistry({"mlp": "morph.backbones.mlp:MLPBackbone"})
    assert list(registry) == ["mlp"] and len(registry) == 1
    assert registry["mlp"] is MLPBackbone
    assert registry["mlp"] is registry["mlp"]
    registry["again"] = MLPBackbone  # a class is an entry too
    assert registry["again"] is MLPBackbone
    del registry["again"]
    assert "again" not in registry
    with pytest.raises(KeyError):
        registry["again"]


def test_every_registered_entry_resolves_to_a_backbone_named_as_registered() -> None:
    for name in BACKBONES:
        assert get_backbone(name).name == name


def test_a_gru_run_does_not_import_torch_geometric() -> None:
    code = (
        "import sys, morph.train\n"
        "from morph.backbones import get_backbone\n"
        "get_backbone('gru'); get_backbone('mlp'); get_backbone('transformer')\n"
        "assert 'torch_geometric' not in sys.modules, 'torch_geometric imported'\n"
        "get_backbone('gnn')\n"
        "assert 'torch_geometric' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_registered_backbone_declares_the_whole_contract() -> None:
    for name in BACKBONES:
        backbone = get_backbone(name)
        assert isinstance(backbone.fixed_width, bool), name
        assert isinstance(backbone.compile_by_default, bool), name
    assert [n for n in BACKBONES if get_backbone(n).fixed_width] == ["mlp"]


def test_an_entry_missing_part_of_the_contract_is_a_clear_error() -> None:
    class Partial:
        name = "partial"

    registry = BackboneRegistry({"partial": Partial})
    with pytest.raises(ValueError, match="lacks Config, presets, fixed_width"):
        registry["partial"]


def test_resolve_preset_is_the_preset_with_the_overrides_type_checked() -> None:
    smp = get_preset("gnn", "smp")
    assert resolve_preset("gnn", "smp") is smp
    assert resolve_preset("gnn", "smp", ["hidden=16"]) == dataclasses.replace(smp, hidden=16)
    with pytest.raises(ValueError, match="has no preset 'huge'; presets: default, "):
        resolve_preset("gnn", "huge")
    with pytest.raises(ValueError, match="unknown backbone field 'width'"):
        resolve_preset("gnn", overrides=["width=3"])
    with pytest.raises(ValueError, match="hidden"):
        resolve_preset("gnn", overrides=["hidden=wide"])
