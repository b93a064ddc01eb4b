"""The backbone contract (morph.backbones.base), checked on every registered backbone.

The ``check_*`` functions take a backbone class and a config, so that they run unchanged on every
entry of :data:`morph.backbones.BACKBONES`, on config variants, and on a backbone registered only
in a test (see ``test_a_new_backbone_needs_only_a_registry_entry``).
"""

from __future__ import annotations

import ast
import copy
import dataclasses
import inspect
import textwrap
import warnings
from typing import Any, ClassVar

import pytest
import torch
from torch import nn
from torch.func import functional_call, stack_module_state, vmap

import morph.backbones as backbones_pkg
from morph.backbones import BACKBONES, BackboneSpec, count_parameters, get_backbone, get_preset
from morph.backbones.base import check_config, check_inputs
from morph.backbones.layers import mask_links
from morph.morphology import MAX_LINKS

from .batches import Batch, make_batch, make_spec

ROLES = ("actor", "critic")
ATOL = 1e-10  # float64: only summation-order differences are allowed

# Config variants that change the computation enough to deserve the full contract checks too.
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "gru-bidirectional": ("gru", {"bidirectional": True}),
    "gnn-sum": ("gnn", {"q_aggregate": "sum"}),
    "gnn-gated": ("gnn", {"conv": "gated"}),
    "gnn-gated-sum": ("gnn", {"conv": "gated", "q_aggregate": "sum"}),
    "gnn-gated-unshared": ("gnn", {"conv": "gated", "shared_rounds": False}),
    "gnn-dense-unshared": ("gnn", {"graph": "dense", "shared_rounds": False}),
    "gnn-dense": ("gnn", {"graph": "dense"}),
    "gnn-auto-rounds": ("gnn", {"rounds": "auto"}),
    "gnn-dense-gated-auto-rounds": ("gnn", {"graph": "dense", "conv": "gated", "rounds": "auto"}),
    "gnn-dense-sum": ("gnn", {"graph": "dense", "q_aggregate": "sum"}),
    "gnn-dense-gated": ("gnn", {"graph": "dense", "conv": "gated"}),
    "gnn-dense-gated-sum": ("gnn", {"graph": "dense", "conv": "gated", "q_aggregate": "sum"}),
    "transformer-sum": ("transformer", {"q_aggregate": "sum"}),
    "transformer-learned": ("transformer", {"position": "learned"}),
    "transformer-torch-attention": ("transformer", {"attention": "torch"}),
    "mlp-plain-critic": ("mlp", {"critic_layer_norm": False}),
    "gru-plain-critic": ("gru", {"critic_layer_norm": False}),
    "gnn-plain-critic": ("gnn", {"critic_layer_norm": False}),
    "transformer-plain-critic": ("transformer", {"critic_layer_norm": False}),
    **{
        f"{name}-crossq-critic": (name, {"critic_layer_norm": False, "critic_batch_renorm": True})
        for name in ("mlp", "gru", "gnn", "transformer")
    },
    "gnn-sum-crossq-critic": (
        "gnn",
        {"q_aggregate": "sum", "critic_layer_norm": False, "critic_batch_renorm": True},
    ),
    "gnn-dense-sum-crossq-critic": (
        "gnn",
        {
            "graph": "dense",
            "q_aggregate": "sum",
            "critic_layer_norm": False,
            "critic_batch_renorm": True,
        },
    ),
}

CASES = [pytest.param(name, {}, id=name) for name in BACKBONES] + [
    pytest.param(name, overrides, id=case) for case, (name, overrides) in VARIANTS.items()
]


def tiny(backbone: Any, **overrides: Any) -> Any:
    """The backbone's "tiny" preset with ``overrides``."""
    return dataclasses.replace(backbone.presets["tiny"], **overrides)


def build(
    backbone: Any, role: str, spec: BackboneSpec, config: Any, seed: int = 0, double: bool = True
) -> nn.Module:
    """A freshly initialised actor or critic (float64 unless ``double=False``).

    A batch-renormalising (CrossQ) critic is built in evaluation mode: only there is it a function
    of each sample alone; in training mode its batch statistics are the state that the SAC core's
    joint pass updates (``tests/sac/test_crossq.py``).
    """
    torch.manual_seed(seed)
    builder = backbone.build_actor if role == "actor" else backbone.build_critic
    module = builder(spec, config)
    if getattr(config, "critic_batch_renorm", False):
        module.eval()
    return module.double() if double else module


def run(module: nn.Module, role: str, batch: Batch) -> tuple[torch.Tensor, ...]:
    """The module's raw outputs on ``batch``."""
    if role == "actor":
        return tuple(module(batch.tokens, batch.mask, batch.globals_))
    return (module(batch.tokens, batch.mask, batch.globals_, batch.actions),)


def real_outputs(module: nn.Module, role: str, batch: Batch) -> torch.Tensor:
    """Outputs at real links (actor: means then log-stds of all real links) or Q, flattened."""
    if role == "actor":
        mean, log_std = run(module, role, batch)
        return torch.cat((mean[batch.mask], log_std[batch.mask]))
    return run(module, role, batch)[0]


def max_links(backbone: Any, spec: BackboneSpec) -> int:
    """The largest N a backbone accepts in these tests."""
    return spec.n_max if backbone.fixed_width else MAX_LINKS


# ----------------------------------------------------------------------------- contract checks


def check_shapes(backbone: Any, config: Any, role: str) -> None:
    """Output shapes and dtypes, finite everywhere, for every N from 1 to MAX_LINKS."""
    spec = make_spec(MAX_LINKS)
    module = build(backbone, role, spec, config, double=False)
    for n in range(1, max_links(backbone, spec) + 1):
        lengths = [n, 1, max(1, n // 2), n]
        batch = make_batch(lengths, n, seed=n, dtype=torch.float32).with_garbage(seed=n)
        outputs = run(module, role, batch)
        expected = [(len(lengths), n)] * 2 if role == "actor" else [(len(lengths),)]
        assert [tuple(o.shape) for o in outputs] == expected, f"N={n}"
        for o in outputs:
            assert o.dtype == torch.float32
            assert torch.isfinite(o).all(), f"non-finite output at N={n}"


def check_garbage_invariance(backbone: Any, config: Any, role: str) -> None:
    """Large random values in padded token/action slots change no real output."""
    spec = make_spec(8)
    module = build(backbone, role, spec, config)
    batch = make_batch([3, 8, 1, 5, 2], 8, seed=1)
    clean = real_outputs(module, role, batch)
    for seed in range(3):
        dirty = real_outputs(module, role, batch.with_garbage(seed))
        torch.testing.assert_close(dirty, clean, rtol=0, atol=ATOL)
    # All outputs (padded links included) stay finite.
    for o in run(module, role, batch.with_garbage(7)):
        assert torch.isfinite(o).all()
    # Even NaN and inf in padded slots reach neither the real outputs nor the parameter gradients.
    pad = ~batch.mask
    poisoned = batch._replace(
        tokens=batch.tokens.masked_fill(pad.unsqueeze(-1), float("nan")),
        actions=batch.actions.masked_fill(pad, float("inf")),
    )
    out = real_outputs(module, role, poisoned)
    torch.testing.assert_close(out, clean, rtol=0, atol=ATOL)
    out.sum().backward()
    for p in module.parameters():
        assert p.grad is None or torch.isfinite(p.grad).all()


def check_alone_equals_batched(backbone: Any, config: Any, role: str) -> None:
    """An arm in a mixed-N padded batch gets the same outputs as the same arm alone, unpadded."""
    spec = make_spec(8)
    module = build(backbone, role, spec, config)
    lengths = [3, 8, 1, 5, 2, 8]
    batch = make_batch(lengths, 8, seed=2).with_garbage(seed=3)
    outputs = run(module, role, batch)
    for i, n in enumerate(lengths):
        alone = run(module, role, batch.row(i, n))
        for o_batch, o_alone in zip(outputs, alone, strict=True):
            expected = o_batch[i : i + 1, :n] if role == "actor" else o_batch[i : i + 1]
            torch.testing.assert_close(o_alone, expected, rtol=0, atol=ATOL, msg=f"arm {i}")


def check_gradient_isolation(backbone: Any, config: Any, role: str) -> None:
    """d(real outputs) / d(padded inputs) is exactly zero; w.r.t. real inputs it is not."""
    spec = make_spec(6)
    module = build(backbone, role, spec, config)
    batch = make_batch([2, 6, 4, 1], 6, seed=4).with_garbage(seed=5)
    tokens = batch.tokens.clone().requires_grad_(True)
    actions = batch.actions.clone().requires_grad_(True)
    batch = batch._replace(tokens=tokens, actions=actions)
    real_outputs(module, role, batch).square().sum().backward()
    pad = ~batch.mask
    assert tokens.grad is not None
    assert torch.equal(tokens.grad[pad], torch.zeros_like(tokens.grad[pad]))
    assert tokens.grad[batch.mask].abs().sum() > 0
    if role == "critic":
        assert actions.grad is not None
        assert torch.equal(actions.grad[pad], torch.zeros_like(actions.grad[pad]))
        assert actions.grad[batch.mask].abs().sum() > 0


def check_output_layer(backbone: Any, config: Any, role: str) -> None:
    """``output_layer`` is the module's own ``Linear`` that produces its outputs (2 per link for
    the actor, 1 for the critic), holding some but not all of its parameters."""
    module = build(backbone, role, make_spec(4), config)
    layer = module.output_layer
    assert isinstance(layer, nn.Linear)
    assert any(m is layer for m in module.modules())
    assert layer.out_features in ((2, 2 * 4) if role == "actor" else (1,))
    everything = {id(p) for p in module.parameters()}
    own = {id(p) for p in layer.parameters()}
    assert own and own < everything
    # it really is the output: perturbing its bias moves every real output
    batch = make_batch([4, 2], 4, seed=1)
    before = real_outputs(module, role, batch)
    with torch.no_grad():
        layer.bias.add_(1.0)
    after = real_outputs(module, role, batch)
    assert (before - after).abs().min() > 0


def check_stateless_and_copyable(backbone: Any, config: Any, role: str) -> None:
    """forward writes nothing on the module; a deepcopy is independent; train == eval mode."""
    module = build(backbone, role, make_spec(5), config)
    batch = make_batch([5, 2, 3], 5, seed=6)
    attrs = dict(vars(module))
    state = {k: v.clone() for k, v in module.state_dict().items()}
    first = real_outputs(module, role, batch)
    assert vars(module).keys() == attrs.keys()
    assert all(vars(module)[k] is v for k, v in attrs.items())
    for k, v in module.state_dict().items():
        assert torch.equal(v, state[k]), k
    twin = copy.deepcopy(module)
    torch.testing.assert_close(real_outputs(twin, role, batch), first, rtol=0, atol=0)
    with torch.no_grad():
        for p in twin.parameters():
            p.add_(0.1)
    torch.testing.assert_close(real_outputs(module, role, batch), first, rtol=0, atol=0)
    module.eval()
    with torch.no_grad():
        torch.testing.assert_close(real_outputs(module, role, batch), first, rtol=0, atol=ATOL)


def check_ensemble_vmap(backbone: Any, config: Any, role: str) -> None:
    """Two modules stacked with ``stack_module_state`` and vmapped give each module's outputs."""
    spec = make_spec(5)
    modules = [build(backbone, role, spec, config, seed=s) for s in (0, 1)]
    params, buffers = stack_module_state(modules)
    skeleton = copy.deepcopy(modules[0]).to("meta")
    batch = make_batch([5, 2, 3], 5, seed=8)
    args = (batch.tokens, batch.mask, batch.globals_) + (
        (batch.actions,) if role == "critic" else ()
    )

    def call(p: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> Any:
        return functional_call(skeleton, (p, b), args)

    with warnings.catch_warnings():
        # PyTorch 2.13 has no vmap rule for fused CPU attention: a (correct) slower fallback.
        warnings.filterwarnings(
            "ignore", message="There is a performance drop", category=UserWarning
        )
        stacked = vmap(call)(params, buffers)
    stacked = stacked if isinstance(stacked, tuple) else (stacked,)
    for k, module in enumerate(modules):
        for o_vmap, o_ref in zip(stacked, run(module, role, batch), strict=True):
            torch.testing.assert_close(o_vmap[k], o_ref, rtol=1e-9, atol=1e-9)


ALL_CHECKS = (
    check_shapes,
    check_garbage_invariance,
    check_alone_equals_batched,
    check_gradient_isolation,
    check_output_layer,
    check_stateless_and_copyable,
    check_ensemble_vmap,
)


# ----------------------------------------------------------------------------- the tests


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize(("name", "overrides"), CASES)
@pytest.mark.parametrize("check", ALL_CHECKS, ids=lambda c: c.__name__.removeprefix("check_"))
def test_contract(check: Any, name: str, overrides: dict[str, Any], role: str) -> None:
    backbone = get_backbone(name)
    check(backbone, tiny(backbone, **overrides), role)


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("name", [n for n in BACKBONES if not get_backbone(n).fixed_width])
def test_accepts_more_links_than_n_max(name: str, role: str) -> None:
    backbone = get_backbone(name)
    module = build(backbone, role, make_spec(4), tiny(backbone))
    n = MAX_LINKS + 4
    batch = make_batch([n, 3], n, seed=9)
    for o in run(module, role, batch):
        assert o.shape[:2] == ((2, n) if role == "actor" else (2,))
        assert torch.isfinite(o).all()


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize(
    ("name", "overrides"),
    [c for c in CASES if not get_backbone(str(c.values[0])).fixed_width],
)
def test_padding_position_is_irrelevant(name: str, overrides: dict[str, Any], role: str) -> None:
    """Sequence/graph/set backbones do not rely on real links coming first in a row."""
    backbone = get_backbone(name)
    module = build(backbone, role, make_spec(7), tiny(backbone, **overrides))
    compact = make_batch([4, 4], 7, seed=10)
    slots = torch.tensor([0, 2, 3, 6])  # real links scattered, order kept
    spread = compact.with_garbage(seed=11)
    row = 1
    tokens = spread.tokens.clone()
    tokens[row] = 5.0
    tokens[row, slots] = compact.tokens[row, :4]
    mask = compact.mask.clone()
    mask[row] = False
    mask[row, slots] = True
    actions = spread.actions.clone()
    actions[row, slots] = compact.actions[row, :4]
    spread = spread._replace(tokens=tokens, mask=mask, actions=actions)
    out_c, out_s = run(module, role, compact), run(module, role, spread)
    for o_c, o_s in zip(out_c, out_s, strict=True):
        if role == "actor":
            torch.testing.assert_close(o_s[row, slots], o_c[row, :4], rtol=0, atol=ATOL)
            torch.testing.assert_close(o_s[0, :4], o_c[0, :4], rtol=0, atol=ATOL)
        else:
            torch.testing.assert_close(o_s, o_c, rtol=0, atol=ATOL)


@pytest.mark.parametrize("name", list(BACKBONES))
def test_presets_and_config(name: str) -> None:
    backbone = get_backbone(name)
    assert backbone.name == name
    assert {"default", "tiny"} <= set(backbone.presets)
    for preset, config in backbone.presets.items():
        assert isinstance(config, backbone.Config), preset
        assert get_preset(name, preset) is config
    config = backbone.presets["default"]
    field = dataclasses.fields(config)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(config, field, getattr(config, field))


@pytest.mark.parametrize("name", list(BACKBONES))
def test_every_config_field_has_a_docstring(name: str) -> None:
    config_cls = get_backbone(name).Config
    tree = ast.parse(textwrap.dedent(inspect.getsource(config_cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    documented = {
        stmt.target.id
        for stmt, nxt in zip(body, body[1:], strict=False)
        if isinstance(stmt, ast.AnnAssign)
        and isinstance(stmt.target, ast.Name)
        and isinstance(nxt, ast.Expr)
        and isinstance(nxt.value, ast.Constant)
        and isinstance(nxt.value.value, str)
    }
    assert documented == {f.name for f in dataclasses.fields(config_cls)}


@pytest.mark.parametrize("name", list(BACKBONES))
def test_default_preset_builds_with_parameters(name: str) -> None:
    backbone = get_backbone(name)
    spec = make_spec(4)
    for role in ROLES:
        module = build(backbone, role, spec, backbone.presets["default"], double=False)
        assert count_parameters(module) > 0
        assert count_parameters(module) > count_parameters(
            build(backbone, role, spec, backbone.presets["tiny"], double=False)
        )


def test_gru_paper_preset() -> None:
    config = get_preset("gru", "paper")
    assert (config.gru_hidden, config.mlp_hidden, config.mlp_layers) == (28, 1024, 4)


def test_count_parameters() -> None:
    layer = nn.Linear(3, 5)
    assert count_parameters(layer) == 3 * 5 + 5
    layer.bias.requires_grad_(False)
    assert count_parameters(layer, trainable_only=True) == 15
    assert count_parameters(layer) == 20


def test_unknown_names_are_rejected_with_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown backbone 'lstm'.*gnn, gru, mlp, transformer"):
        get_backbone("lstm")
    with pytest.raises(ValueError, match="no preset 'huge'.*default.*paper.*tiny"):
        get_preset("gru", "huge")


def test_mlp_rejects_more_links_than_n_max() -> None:
    backbone = get_backbone("mlp")
    spec = make_spec(4)
    batch = make_batch([5, 2], 5)
    for role in ROLES:
        module = build(backbone, role, spec, tiny(backbone))
        with pytest.raises(ValueError, match="built for at most n_max=4 links.*N=5"):
            run(module, role, batch)


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("name", list(BACKBONES))
def test_bad_inputs_are_rejected(name: str, role: str) -> None:
    backbone = get_backbone(name)
    module = build(backbone, role, make_spec(4), tiny(backbone))
    batch = make_batch([4, 2], 4)
    bad = [
        (batch._replace(tokens=batch.tokens[..., :3]), "tokens must have shape"),
        (batch._replace(mask=batch.mask.double()), "mask must be a bool tensor"),
        (batch._replace(mask=batch.mask[:, :3]), "mask must be a bool tensor"),
        (batch._replace(globals_=batch.globals_[:, :0]), "globals_ must have shape"),
    ]
    if role == "critic":
        bad.append((batch._replace(actions=batch.actions[:, :3]), "actions must have shape"))
    for wrong, message in bad:
        with pytest.raises(ValueError, match=message):
            run(module, role, wrong)


@pytest.mark.parametrize("name", list(BACKBONES))
def test_wrong_config_type_is_rejected(name: str) -> None:
    backbone = get_backbone(name)
    other = get_backbone(next(n for n in BACKBONES if n != name))
    with pytest.raises(ValueError, match=f"expected a {backbone.Config.__name__}"):
        backbone.build_actor(make_spec(4), other.presets["tiny"])


def test_spec_is_validated() -> None:
    with pytest.raises(ValueError, match="n_max must be a positive int"):
        BackboneSpec(token_dim=4, global_dim=1, n_max=0)
    with pytest.raises(ValueError, match="global_dim must be an int >= 0"):
        BackboneSpec(token_dim=4, global_dim=-1, n_max=3)


# ----------------------------------------------------------------------------- the registry


@dataclasses.dataclass(frozen=True)
class _MeanConfig:
    """Config of the test-only backbone."""

    hidden: int = 4
    """Width of the per-link layer."""


class _MeanActor(nn.Module):
    def __init__(self, spec: BackboneSpec, config: _MeanConfig) -> None:
        super().__init__()
        self.spec = spec
        self.trunk = nn.Linear(spec.token_dim + spec.global_dim, config.hidden)
        self.head = nn.Linear(config.hidden, 2)

    @property
    def output_layer(self) -> nn.Module:
        return self.head

    def forward(
        self, tokens: torch.Tensor, mask: torch.Tensor, globals_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        check_inputs(self.spec, tokens, mask, globals_)
        g = globals_.unsqueeze(1).expand(-1, tokens.shape[1], -1)  # [B, N, G]
        x = torch.cat((mask_links(tokens, mask), g), dim=-1)  # [B, N, F + G]
        out = self.head(torch.tanh(self.trunk(x)))  # [B, N, 2]
        return out[..., 0], out[..., 1]


class _MeanCritic(nn.Module):
    def __init__(self, spec: BackboneSpec, config: _MeanConfig) -> None:
        super().__init__()
        self.spec = spec
        self.trunk = nn.Linear(spec.token_dim + 1, config.hidden)
        self.head = nn.Linear(config.hidden + spec.global_dim, 1)

    @property
    def output_layer(self) -> nn.Module:
        return self.head

    def forward(
        self,
        tokens: torch.Tensor,
        mask: torch.Tensor,
        globals_: torch.Tensor,
        actions: torch.Tensor,
    ) -> torch.Tensor:
        check_inputs(self.spec, tokens, mask, globals_, actions)
        x = torch.cat((mask_links(tokens, mask), mask_links(actions, mask).unsqueeze(-1)), -1)
        h = mask_links(torch.tanh(self.trunk(x)), mask).sum(1) / mask.sum(1, keepdim=True)
        return self.head(torch.cat((h, globals_), dim=-1)).squeeze(-1)  # [B]


class _MeanBackbone:
    """A per-link MLP with mean pooling: a backbone defined outside morph."""

    name: ClassVar[str] = "mean"
    Config: ClassVar[type] = _MeanConfig
    presets: ClassVar[dict[str, _MeanConfig]] = {"default": _MeanConfig(8), "tiny": _MeanConfig()}
    fixed_width: ClassVar[bool] = False
    compile_by_default: ClassVar[bool] = False

    @staticmethod
    def build_actor(spec: BackboneSpec, config: _MeanConfig) -> nn.Module:
        check_config(config, _MeanConfig)
        return _MeanActor(spec, config)

    @staticmethod
    def build_critic(spec: BackboneSpec, config: _MeanConfig) -> nn.Module:
        check_config(config, _MeanConfig)
        return _MeanCritic(spec, config)


def test_a_new_backbone_needs_only_a_registry_entry(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(backbones_pkg.BACKBONES, "mean", _MeanBackbone)
    backbone = get_backbone("mean")
    assert backbone is _MeanBackbone
    assert get_preset("mean", "tiny") == _MeanConfig()
    for role in ROLES:
        for check in ALL_CHECKS:
            check(backbone, _MeanBackbone.presets["tiny"], role)
    monkeypatch.undo()
    with pytest.raises(ValueError, match="unknown backbone 'mean'"):
        get_backbone("mean")
