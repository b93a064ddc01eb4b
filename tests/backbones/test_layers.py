"""Tests of morph.backbones.layers and the helpers of morph.backbones.base."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from morph.backbones.base import check_positive
from morph.backbones.layers import (
    gru_step,
    link_position_features,
    make_mlp,
    mask_links,
    masked_mean,
)


def test_make_mlp() -> None:
    mlp = make_mlp(3, 8, 2, 5)
    assert [type(m) for m in mlp] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear]
    assert mlp(torch.zeros(7, 3)).shape == (7, 5)
    trunk = make_mlp(3, 8, 1, None)
    assert [type(m) for m in trunk] == [nn.Linear, nn.ReLU]
    assert len(make_mlp(3, 8, 0, None)) == 0
    normed = make_mlp(3, 8, 2, 1, layer_norm=True)
    kinds = [nn.Linear, nn.LayerNorm, nn.ReLU] * 2 + [nn.Linear]
    assert [type(m) for m in normed] == kinds
    x = torch.randn(5, 3) * 1e3  # huge inputs: the hidden features stay normalised
    hidden = normed[:2](x)
    assert torch.allclose(hidden.mean(-1), torch.zeros(5), atol=1e-4)


def test_mask_links_zeroes_padding_even_nan() -> None:
    x = torch.tensor([[1.0, float("nan")], [float("inf"), 2.0]])
    mask = torch.tensor([[True, False], [False, True]])
    assert mask_links(x, mask).tolist() == [[1.0, 0.0], [0.0, 2.0]]
    assert mask_links(x.unsqueeze(-1).expand(2, 2, 3), mask)[0, 1].tolist() == [0.0] * 3


def test_link_position_features_count_real_links_only() -> None:
    mask = torch.tensor([[True, True, False, False], [True, False, True, True]])
    pos = link_position_features(mask, torch.float64)
    assert pos.shape == (2, 4, 2)
    assert pos[0, :2].tolist() == [[0.5, 0.5], [1.0, 0.5]]
    third = 1 / 3
    torch.testing.assert_close(
        pos[1, [0, 2, 3]],
        torch.tensor([[third, third], [2 * third, third], [1.0, third]], dtype=torch.float64),
    )


def test_masked_mean() -> None:
    x = torch.tensor([[[1.0], [3.0], [100.0]], [[2.0], [float("nan")], [4.0]]])
    mask = torch.tensor([[True, True, False], [True, False, True]])
    assert masked_mean(x, mask).tolist() == [[2.0], [3.0]]


def test_check_positive() -> None:
    check_positive(a=1, b=2)
    for bad in (0, -3, 1.0, True, "2"):
        with pytest.raises(ValueError, match="x must be a positive int"):
            check_positive(x=bad)  # type: ignore[arg-type]


def test_gru_step_is_nn_gru_cell() -> None:
    torch.manual_seed(0)
    cell = nn.GRUCell(5, 7).double()
    x = torch.randn(4, 5, dtype=torch.float64)
    h = torch.randn(4, 7, dtype=torch.float64)
    x_rz, x_n = nn.functional.linear(x, cell.weight_ih, cell.bias_ih).split((14, 7), dim=-1)
    torch.testing.assert_close(gru_step(cell, x_rz, x_n, h), cell(x, h))
