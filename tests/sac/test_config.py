"""SACConfig validation and the update schedule."""

from __future__ import annotations

import dataclasses

import pytest

from morph.sac import SACConfig, updates_due


def test_defaults_are_the_documented_ones():
    cfg = SACConfig()
    assert (cfg.gamma, cfg.tau, cfg.batch_size) == (0.99, 0.005, 256)
    assert cfg.actor_lr == cfg.critic_lr == cfg.alpha_lr == 3e-4
    assert cfg.alpha_mode == "auto-shared"
    assert cfg.target_entropy_per_joint == -1.0
    assert (cfg.critic_loss, cfg.huber_delta) == ("mse", 1.0)
    assert (cfg.her_future_k, cfg.her_strategy) == (0, "future")
    assert cfg.backup_entropy is True
    assert isinstance(cfg.learning_starts, int) and isinstance(cfg.buffer_size, int)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("gamma", 1.0, r"gamma must be in \[0, 1\)"),
        ("gamma", -0.1, r"gamma must be in \[0, 1\)"),
        ("tau", 0.0, r"tau must be in \(0, 1\]"),
        ("tau", 1.5, r"tau must be in \(0, 1\]"),
        ("actor_lr", 0.0, "actor_lr must be > 0"),
        ("init_alpha", -1.0, "init_alpha must be > 0"),
        ("updates_per_step", 0.0, "updates_per_step must be > 0"),
        ("batch_size", 0, "batch_size must be >= 1"),
        ("learning_starts", 5e3, "learning_starts must be an int"),
        ("buffer_size", True, "buffer_size must be an int"),
        ("alpha_mode", "auto", "alpha_mode must be one of"),
        ("log_std_min", 3.0, "log_std_min must be < log_std_max"),
        ("gamma", float("nan"), "gamma must be a finite number"),
        ("max_grad_norm", 0.0, "max_grad_norm must be > 0"),
        ("target_update_interval", 0, "target_update_interval must be >= 1"),
        ("critic_loss", "l1", "critic_loss must be one of"),
        ("huber_delta", 0.0, "huber_delta must be > 0"),
        ("her_strategy", "final", r"her_strategy must be one of \('future', 'window'\)"),
        ("backup_entropy", "no", "backup_entropy must be a bool"),
    ],
)
def test_bad_values_raise_clear_errors(field, value, match):
    with pytest.raises(ValueError, match=match):
        SACConfig(**{field: value})


def test_dict_round_trip_and_unknown_keys():
    cfg = SACConfig(gamma=0.9, alpha_mode="fixed", max_grad_norm=10.0)
    assert SACConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown SACConfig field"):
        SACConfig.from_dict({"gama": 0.9})
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gamma = 0.5  # type: ignore[misc]


def test_updates_due_counts_arm_steps_from_learning_starts():
    cfg = SACConfig(learning_starts=100, updates_per_step=0.25)
    assert updates_due(cfg, 0) == 0
    assert updates_due(cfg, 99) == 0
    assert updates_due(cfg, 100) == 0  # 1 earning transition * 0.25
    assert updates_due(cfg, 103) == 1
    assert updates_due(cfg, 499) == 100
    one = SACConfig(learning_starts=0, updates_per_step=1.0)
    assert [updates_due(one, s) for s in (0, 1, 8)] == [0, 1, 8]
    # No float round-off loss: 100 transitions at 0.29 earn 29 updates, not 28.
    assert updates_due(SACConfig(learning_starts=1, updates_per_step=0.29), 100) == 29
    with pytest.raises(ValueError, match="arm_steps must be an int >= 0"):
        updates_due(cfg, -1)
