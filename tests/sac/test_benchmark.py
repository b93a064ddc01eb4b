"""The update/act benchmark CLI runs end to end (no timing is asserted)."""

from __future__ import annotations

import re

from morph.sac.benchmark import main, synthetic_batch


def test_benchmark_runs_and_reports_medians(capsys):
    lines = main(
        [
            "--backbone",
            "mlp",
            "--preset",
            "tiny",
            "--batch-size",
            "16",
            "--warmup",
            "1",
            "--repeats",
            "2",
            "--num-envs",
            "3",
        ]
    )
    assert lines[0].startswith("mlp/tiny on cpu")
    assert re.match(r"update: median [\d.]+ ms \(IQR .*n=2\), [\d.]+ updates/s", lines[1])
    assert re.match(r"act \(K=3\): median [\d.]+ ms", lines[2])
    assert capsys.readouterr().out.count("\n") == 3


def test_synthetic_batch_follows_the_layout():
    b = synthetic_batch(64, 5, seed=3)
    n = b.mask.sum(-1)
    assert n.min() >= 1 and n.max() <= 5
    assert not (b.mask[:, 1:] & ~b.mask[:, :-1]).any()  # real links first
    assert (b.tokens[~b.mask] == 0).all() and (b.actions[~b.mask] == 0).all()
    assert (b.group == n - 1).all()
