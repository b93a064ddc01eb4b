"""Grid expansion, hashing, stage dependencies, include/extends and validation of sweep YAMLs."""

from __future__ import annotations

import hashlib
import json
import textwrap
from pathlib import Path

import pytest

from morph.sweep.load import load_sweep
from morph.sweep.schema import HASH_LENGTH, RunSpec, SpecError

BASELINES = Path(__file__).resolve().parents[2] / "baselines"

BASE = """
experiment: exp
program: fake_train
args: {total_steps: 500, eval_every: 100, set: {sac.gamma: 0.98}}
grid: {backbone: [gru, mlp], seed: [0, 1, 2]}
stages:
  - name: pretrain
    args: {eval_envs: ["1-1", env1, env4]}
    variants:
      - {name: train-2+4, args: {envs: ["1-1", env1]}}
      - {name: train-4, args: {envs: [env1]}}
  - name: finetune
    tags: {target: env4}
    args: {envs: env4}
    variants:
      - name: scratch
      - name: pretrained-2+4
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-2+4}}
      - name: pretrained-4
        init_from: {stage: pretrain, match: [backbone, seed], where: {condition: train-4}}
sizes:
  full: {}
  smoke: {args: {total_steps: 50}, grid: {seed: [0]}, stages: {finetune: {args: {total_steps: 20}}}}
"""


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_grid_counts_and_tags(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, "e.yaml", BASE))
    assert len(sweep.runs) == 2 * 3 * (2 + 3)
    stages = [r.stage for r in sweep.runs]
    assert stages.index("finetune") == 12  # every pretrain run comes first
    run = next(
        r for r in sweep.runs if r.tags["condition"] == "pretrained-4" and r.args["seed"] == "2"
    )
    assert run.tags == {
        "experiment": "exp",
        "stage": "finetune",
        "size": "full",
        "backbone": run.args["backbone"],
        "seed": "2",
        "condition": "pretrained-4",
        "target": "env4",
    }
    assert run.args["envs"] == "env4" and run.args["total_steps"] == "500"
    assert run.sets == {"sac.gamma": "0.98"}
    assert run.run_id.startswith(f"exp/finetune/{run.args['backbone']}-pretrained-4-s2-")
    assert len(run.run_id.rsplit("-", 1)[1]) == HASH_LENGTH
    pre = next(r for r in sweep.runs if r.stage == "pretrain")
    assert pre.args["envs"] == "1-1,env1" and pre.args["eval_envs"] == "1-1,env1,env4"


def test_sizes_override_in_precedence_order(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, "e.yaml", BASE), size="smoke")
    assert len(sweep.runs) == 2 * 1 * 5
    assert {r.args["total_steps"] for r in sweep.runs if r.stage == "pretrain"} == {"50"}
    assert {r.args["total_steps"] for r in sweep.runs if r.stage == "finetune"} == {"20"}
    assert {r.tags["size"] for r in sweep.runs} == {"smoke"}
    with pytest.raises(SpecError, match=r"unknown size 'huge'.*\['full', 'smoke'\]"):
        load_sweep(tmp_path / "e.yaml", size="huge")


def test_dependencies_resolve_to_the_matching_run(tmp_path: Path) -> None:
    sweep = load_sweep(write(tmp_path, "e.yaml", BASE))
    by_id = sweep.by_id()
    for run in sweep.runs:
        if run.stage == "pretrain" or run.tags["condition"] == "scratch":
            assert run.init_from is None and run.init_kind is None
            continue
        dep = by_id[run.init_from]
        assert run.init_kind == "run"
        assert dep.stage == "pretrain"
        assert (dep.args["backbone"], dep.args["seed"]) == (run.args["backbone"], run.args["seed"])
        assert dep.tags["condition"] == "train-" + run.tags["condition"].removeprefix("pretrained-")
        args = run.command_args(Path("/root"))
        assert args[args.index("--init-from") + 1] == f"/root/{dep.run_id}/checkpoint.pt"


def test_hash_is_stable_and_independent_of_key_order(tmp_path: Path) -> None:
    reordered = """
    sizes:
      smoke: {stages: {finetune: {args: {total_steps: 20}}}, grid: {seed: [0]}, args: {total_steps: 50}}
      full: {}
    stages:
      - variants:
          - {args: {envs: ["1-1", env1]}, name: train-2+4}
          - {name: train-4, args: {envs: [env1]}}
        args: {eval_envs: ["1-1", env1, env4]}
        name: pretrain
      - tags: {target: env4}
        name: finetune
        variants:
          - name: scratch
          - init_from: {where: {condition: train-2+4}, match: [backbone, seed], stage: pretrain}
            name: pretrained-2+4
          - name: pretrained-4
            init_from: {match: [backbone, seed], stage: pretrain, where: {condition: train-4}}
        args: {envs: env4}
    grid: {seed: [0, 1, 2], backbone: [gru, mlp]}
    args: {set: {sac.gamma: 0.98}, eval_every: 100, total_steps: 500}
    program: fake_train
    experiment: exp
    """
    a = load_sweep(write(tmp_path, "a.yaml", BASE))
    b = load_sweep(write(tmp_path, "b.yaml", reordered))
    assert sorted(r.run_id for r in a.runs) == sorted(r.run_id for r in b.runs)
    assert [r.run_id for r in load_sweep(tmp_path / "a.yaml").runs] == [r.run_id for r in a.runs]
    # a different value is a different run
    c = load_sweep(write(tmp_path, "c.yaml", BASE.replace("sac.gamma: 0.98", "sac.gamma: 0.99")))
    assert not {r.run_id for r in a.runs} & {r.run_id for r in c.runs}


def test_hash_input_is_the_documented_json() -> None:
    run = RunSpec(
        experiment="e",
        stage="s",
        name="gru-s0",
        program="morph.train",
        args={"seed": "0", "backbone": "gru", "envs": "env1"},
        sets={"sac.gamma": "0.98"},
        tags={"stage": "s", "experiment": "e"},
        init_from="e/p/gru-s0-12345678",
        init_kind="run",
        env={"PYTHONPATH": "/somewhere"},
    )
    expected = {
        "program": "morph.train",
        "args": {"backbone": "gru", "envs": "env1", "seed": "0"},
        "set": {"sac.gamma": "0.98"},
        "tags": {"experiment": "e", "stage": "s"},
        "init_from": {"run": "e/p/gru-s0-12345678"},
    }
    digest = hashlib.sha256(
        json.dumps(expected, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    assert run.hash == digest
    assert run.run_id == f"e/s/gru-s0-{digest[:8]}"
    # env and the display-only --no-progress are not part of the identity
    assert RunSpec(**{**run.__dict__, "env": {}}).hash == digest
    quiet = RunSpec(**{**run.__dict__, "args": {**run.args, "no_progress": "true"}})
    assert quiet.hash == digest and "--no-progress" in quiet.command_args(Path("/r"))


def test_extends_merges_stages_by_name(tmp_path: Path) -> None:
    write(tmp_path, "base.yaml", BASE)
    child = write(
        tmp_path,
        "child.yaml",
        """
        extends: base.yaml
        experiment: child
        grid: {backbone: [gnn]}
        stages:
          - name: finetune
            args: {finetune: frozen-trunk}
          - name: extra
            args: {envs: env7}
        """,
    )
    sweep = load_sweep(child)
    assert {r.experiment for r in sweep.runs} == {"child"}
    assert [s for s in dict.fromkeys(r.stage for r in sweep.runs)] == [
        "pretrain",
        "finetune",
        "extra",
    ]
    fine = [r for r in sweep.runs if r.stage == "finetune"]
    assert len(fine) == 3 * 3 and all(r.args["finetune"] == "frozen-trunk" for r in fine)
    assert all(r.args["envs"] == "env4" and r.tags["target"] == "env4" for r in fine)
    assert {r.args["backbone"] for r in sweep.runs} == {"gnn"}


def test_extends_cycle_is_reported(tmp_path: Path) -> None:
    write(tmp_path, "x.yaml", "extends: y.yaml\n")
    write(tmp_path, "y.yaml", "extends: x.yaml\n")
    with pytest.raises(SpecError, match="'extends' cycle"):
        load_sweep(tmp_path / "x.yaml")


def test_include_expands_each_experiment_under_its_name(tmp_path: Path) -> None:
    write(tmp_path, "one.yaml", BASE)
    write(tmp_path, "two.yaml", BASE.replace("experiment: exp", "experiment: two"))
    comp = write(
        tmp_path,
        "all.yaml",
        """
        experiment: everything
        include: [one.yaml, two.yaml]
        grid: {backbone: [gru, mlp, gnn]}
        """,
    )
    sweep = load_sweep(comp, size="smoke")
    assert sweep.name == "everything" and sweep.experiments == ("exp", "two")
    assert len(sweep.runs) == 2 * 3 * 5
    alone = load_sweep(tmp_path / "one.yaml", size="smoke")
    shared = {r.run_id for r in sweep.runs} & {r.run_id for r in alone.runs}
    assert len(shared) == len(alone.runs)  # the same runs: done once


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (
            "experiment: e\nstages: [{name: s, args: {envs: env1, seed: 0, backbone: gru}}]\nbogus: 1\n",
            r"unknown key\(s\) \['bogus'\].*expected keys",
        ),
        ("stages: [{name: s}]\n", "missing required key 'experiment'"),
        (
            "experiment: e\nstages: [{name: s, args: {envs: env1, seed: 0}}]\n",
            r"lacks required argument\(s\) \['backbone'\]",
        ),
        (
            "experiment: e\nstages: [{name: s, args: {envs: env1, seed: 0, backbone: gru, lr: 1}}]\n",
            "unknown training argument 'lr'.*'set'",
        ),
        (
            "experiment: e\nstages: [{name: s, args: {run_dir: x}}]\n",
            "'run_dir' may not be set here",
        ),
        (
            "experiment: e\nstages: [{name: s, args: {no_progress: 1}}]\n",
            "a switch takes true or false",
        ),
        (
            "experiment: e\ngrid: {seed: 3}\nstages: [{name: s}]\n",
            "grid axis must be a non-empty list",
        ),
        ("experiment: e\ntags: {seed: 1}\nstages: [{name: s}]\n", "tag 'seed' is set by the sweep"),
        (
            "experiment: e\nresources: {cpus: 0}\nstages: [{name: s}]\n",
            r"cpus: CPUs per run \(> 0\); got 0",
        ),
        (
            "experiment: e\nstages: [{name: s, variants: [{name: a, init_from: {stage: s}}]}]\n",
            "must come before stage 's'",
        ),
        ("experiment: e\nstages: [{name: s, init_from: {stage: nope}}]\n", "unknown stage 'nope'"),
        ("experiment: e\nstages: [{name: s}, {name: s}]\n", "duplicate stage name 's'"),
        ("experiment: e\nstages: []\n", "non-empty list of stages"),
        ("- a\n- b\n", "top level must be a mapping"),
        ("experiment: e\nstages: [{name: s\n", "not valid YAML"),
        (  # safe_load: a tag that would run code is refused, never constructed
            "experiment: !!python/object/apply:os.system [echo pwned]\nstages: [{name: s}]\n",
            "not valid YAML: could not determine a constructor for the tag",
        ),
    ],
)
def test_invalid_yaml_is_explained(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(SpecError, match=match):
        load_sweep(write(tmp_path, "bad.yaml", text))


def test_ambiguous_or_missing_dependency_is_explained(tmp_path: Path) -> None:
    ambiguous = BASE.replace(
        "match: [backbone, seed], where: {condition: train-4}", "match: [backbone]"
    )
    with pytest.raises(SpecError, match=r"matches 6 runs of stage 'pretrain'.*add keys"):
        load_sweep(write(tmp_path, "a.yaml", ambiguous))
    missing = BASE.replace("where: {condition: train-4}", "where: {condition: train-9}")
    with pytest.raises(
        SpecError,
        match="matches no run of stage 'pretrain' with backbone=gru, seed=0, condition=train-9",
    ):
        load_sweep(write(tmp_path, "m.yaml", missing))


def test_variant_may_not_set_a_grid_axis(tmp_path: Path) -> None:
    text = BASE.replace(
        "{name: train-4, args: {envs: [env1]}}", "{name: train-4, args: {envs: [env1], seed: 5}}"
    )
    with pytest.raises(SpecError, match=r"sets \['seed'\], which are grid axes"):
        load_sweep(write(tmp_path, "v.yaml", text))


def test_set_and_init_from_grid_axes(tmp_path: Path) -> None:
    ckpt = tmp_path / "given.pt"
    text = f"""
    experiment: g
    args: {{backbone: gru, envs: env1}}
    grid: {{seed: [0], set.sac.batch_size: [64, 128], init_from: [null, {ckpt}]}}
    stages: [{{name: train}}]
    """
    sweep = load_sweep(write(tmp_path, "g.yaml", text))
    assert len(sweep.runs) == 4
    assert {(r.sets["sac.batch_size"], r.init_kind) for r in sweep.runs} == {
        ("64", None),
        ("128", None),
        ("64", "path"),
        ("128", "path"),
    }
    assert {r.tags["sac.batch_size"] for r in sweep.runs} == {"64", "128"}
    given = [r for r in sweep.runs if r.init_kind == "path"]
    assert all(r.init_from == str(ckpt) and r.tags["condition"] == "pretrained" for r in given)


EXPECTED_COUNTS = {
    "a_transfer_2+4_to_3.yaml": (5, 10 * 5),
    "b_transfer_3_to_4.yaml": (3, 10 * 3),
    "c_sample_complexity.yaml": (9, 10 * 9),
    "d_domain_randomisation.yaml": (7, 5 * 7),  # the paper's 6 agents and dr-reach
    "e_backbones.yaml": (4 * 24, 4 * 205),
    "f_learning_env4.yaml": (4, 4 * 3),
    "h_extrapolation.yaml": (2, 4 * 5),
}


@pytest.mark.parametrize("name", sorted(EXPECTED_COUNTS))
def test_baselines_expand_at_both_sizes(name: str) -> None:
    smoke = load_sweep(BASELINES / name, size="smoke")
    full = load_sweep(BASELINES / name, size="full")
    assert (len(smoke.runs), len(full.runs)) == EXPECTED_COUNTS[name]
    assert all(r.args["preset"] == "tiny" and int(r.args["total_steps"]) <= 500 for r in smoke.runs)
    # only gru has a paper preset
    beyond_paper = ("e_backbones.yaml", "f_learning_env4.yaml", "h_extrapolation.yaml")
    preset = "default" if name in beyond_paper else "paper"
    assert all(r.args["final_eval_episodes"] == "200" for r in full.runs)
    assert {r.args["preset"] for r in full.runs} == {preset}
    assert all("--no-progress" in r.command_args(Path("/r")) for r in full.runs)
    for run in full.runs:
        assert {"experiment", "stage", "condition", "seed", "backbone", "size"} <= set(run.tags)


def test_baseline_protocols() -> None:
    a = load_sweep(BASELINES / "a_transfer_2+4_to_3.yaml")
    conds = {(r.stage, r.tags["condition"], r.args["envs"]) for r in a.runs}
    assert conds == {
        ("pretrain", "train-2+4", "1-1,env1"),
        ("pretrain", "train-4", "env1"),
        ("finetune", "scratch", "env4"),
        ("finetune", "pretrained-2+4", "env4"),
        ("finetune", "pretrained-4", "env4"),
    }
    assert {r.args["seed"] for r in a.runs} == {str(s) for s in range(10)}
    d = load_sweep(BASELINES / "d_domain_randomisation.yaml")
    dr = [r for r in d.runs if r.tags["condition"] == "dr"]
    assert {r.args["envs"] for r in dr} == {"choice:env1/env2/env3/env4/env5"}
    assert all(r.args["eval_envs"] == ",".join(f"env{i}" for i in range(1, 10)) for r in d.runs)
    e = load_sweep(BASELINES / "e_backbones.yaml", size="smoke")
    assert {r.args["backbone"] for r in e.runs} == {"gru", "mlp", "gnn", "transformer"}
    gru_a = {
        r.run_id for r in load_sweep(BASELINES / "a_transfer_2+4_to_3.yaml", size="smoke").runs
    }
    assert gru_a <= {r.run_id for r in e.runs}


def test_the_extrapolation_split_tests_outside_what_it_trains_on() -> None:
    from morph.morphology import L, parse_sampler, parse_spec

    runs = load_sweep(BASELINES / "h_extrapolation.yaml", size="morph").runs
    assert {r.args["backbone"] for r in runs} == {"gru", "mlp", "gnn", "transformer"}
    (envs,) = {r.args["envs"] for r in runs}
    sampler = parse_sampler(envs)
    lo, hi = sampler.length_range
    assert sampler.n_links == (2, 4) and sampler.noise_prob == 0.0
    (evals,) = {r.args["eval_envs"] for r in runs}
    arms = [parse_spec(s) for s in evals.split(",")]
    assert all(m.noise_u is None and m.beta is None for m in arms)

    def inside(m) -> bool:
        units = [x / L for x in m.lengths]
        return 2 <= m.n_links <= 4 and all(lo <= u <= hi for u in units)

    more_links = [m for m in arms if m.n_links > 4]
    other_lengths = [m for m in arms if m.n_links <= 4 and not inside(m)]
    assert {m.n_links for m in more_links} == {5, 6}
    assert any(max(m.lengths) / L > hi for m in other_lengths)
    assert any(min(m.lengths) / L < lo for m in other_lengths)
    assert sum(inside(m) for m in arms) >= 3  # and arms inside the training distribution


MATCHED_SIZES = [
    ("f_learning_env4", "morph-matched-gnn"),
    ("f_learning_env4", "morph-matched-transformer"),
    ("a_transfer_2+4_to_3", "cpu-morph-matched-gnn"),
    ("a_transfer_2+4_to_3", "cpu-morph-matched-transformer"),
    ("d_domain_randomisation", "cpu-morph-matched-gnn"),
    ("d_domain_randomisation", "cpu-morph-matched-transformer"),
    ("h_extrapolation", "morph-matched-gnn"),
    ("h_extrapolation", "morph-matched-transformer"),
]


@pytest.mark.parametrize(("experiment", "size"), MATCHED_SIZES)
def test_the_matched_rows_have_the_grus_parameter_budget(experiment: str, size: str) -> None:
    from morph.backbones import count_parameters, get_backbone
    from morph.backbones.base import BackboneSpec
    from morph.config import apply_overrides
    from morph.layout import GLOBAL_DIM, TOKEN_DIM

    spec = BackboneSpec(token_dim=TOKEN_DIM, global_dim=GLOBAL_DIM, n_max=3)

    def counts(name: str, overrides: list[str]) -> tuple[int, int]:
        backbone = get_backbone(name)
        config = apply_overrides(backbone.presets["default"], overrides, "backbone")
        actor, critic = backbone.build_actor(spec, config), backbone.build_critic(spec, config)
        return count_parameters(actor), count_parameters(critic)

    runs = load_sweep(BASELINES / f"{experiment}.yaml", size=size).runs
    assert {r.args["seed"] for r in runs} == {"0", "1", "2"}
    (backbone,) = {r.args["backbone"] for r in runs}
    assert size.endswith(backbone)
    overrides = [
        f"{k.partition('.')[2]}={v}" for k, v in runs[0].sets.items() if k.startswith("backbone.")
    ]
    assert overrides  # the size does change the network
    actor, critic = counts(backbone, overrides)
    gru_actor, gru_critic = counts("gru", [])
    assert abs(actor / gru_actor - 1) <= 0.2 and abs(critic / gru_critic - 1) <= 0.2
    assert abs((actor + 2 * critic) / (gru_actor + 2 * gru_critic) - 1) <= 0.2


@pytest.mark.parametrize(("experiment", "size"), MATCHED_SIZES)
def test_a_matched_row_is_its_cells_default_row_resized(experiment: str, size: str) -> None:
    """Every cell resizes a backbone the same way, and changes nothing else of the cell's default
    rows (size morph or cpu-morph): the runs differ from them only by the backbone overrides."""
    base = "morph" if size.startswith("morph-") else "cpu-morph"
    matched = load_sweep(BASELINES / f"{experiment}.yaml", size=size).runs
    (backbone,) = {r.args["backbone"] for r in matched}
    f_runs = load_sweep(BASELINES / "f_learning_env4.yaml", size=f"morph-matched-{backbone}").runs
    resize = {k: v for k, v in f_runs[0].sets.items() if k.startswith("backbone.")}
    defaults = {
        (r.stage, r.tags.get("condition"), r.args["seed"]): r
        for r in load_sweep(BASELINES / f"{experiment}.yaml", size=base).runs
        if r.args["backbone"] == backbone
    }
    for run in matched:
        default = defaults[(run.stage, run.tags.get("condition"), run.args["seed"])]
        assert dict(run.sets) == {**default.sets, **resize}
        assert run.args == default.args
        assert run.run_id != default.run_id


def test_the_cpu_morph_sizes_are_one_protocol_and_share_run_ids() -> None:
    """Every paper experiment has the morph rows' size (recipe morph2, default preset, 200 final
    episodes); the backbone composite's runs at that size are the single YAMLs' very runs."""
    singles = ("a_transfer_2+4_to_3", "b_transfer_3_to_4", "c_sample_complexity")
    singles += ("d_domain_randomisation",)
    ids: set[str] = set()
    for name in singles:
        runs = load_sweep(BASELINES / f"{name}.yaml", size="cpu-morph").runs
        assert {r.args["recipe"] for r in runs} == {"morph2"}, name
        assert {r.args["preset"] for r in runs} == {"default"}, name
        assert {r.args["final_eval_episodes"] for r in runs} == {"200"}, name
        assert {r.args["seed"] for r in runs} == {str(s) for s in range(5)}, name
        assert all(int(r.args["total_steps"]) <= 100_000 for r in runs), name
        ids |= {r.run_id for r in runs}
    e = load_sweep(BASELINES / "e_backbones.yaml", size="cpu-morph")
    assert {r.args["backbone"] for r in e.runs} == {"gru", "mlp", "gnn", "transformer"}
    assert ids <= {r.run_id for r in e.runs}


def test_the_cpu_sizes_are_the_papers_recipe_at_one_protocol() -> None:
    """The reproduction rows of every paper experiment at CPU size: plain SAC (the paper's
    recipe), the gru's default preset, 150k arm-steps of (pre)training and 60k on a fine-tune's
    target, 5 seeds, the paper's 200 test episodes."""
    stages = {
        "a_transfer_2+4_to_3": {("pretrain", 150_000), ("finetune", 60_000)},
        "b_transfer_3_to_4": {("pretrain", 150_000), ("finetune", 60_000)},
        "c_sample_complexity": {
            ("pretrain", 150_000),
            ("finetune-4link", 60_000),
            ("finetune-3link", 60_000),
        },
        "d_domain_randomisation": {("train", 150_000)},
    }
    for name, expected in stages.items():
        runs = load_sweep(BASELINES / f"{name}.yaml", size="cpu").runs
        assert {r.args["recipe"] for r in runs} == {"sac"}, name
        assert {r.args["preset"] for r in runs} == {"default"}, name
        assert {r.args["backbone"] for r in runs} == {"gru"}, name
        assert {r.args["seed"] for r in runs} == {str(s) for s in range(5)}, name
        assert {r.args["final_eval_episodes"] for r in runs} == {"200"}, name
        steps = {(r.stage, int(r.args["total_steps"])) for r in runs}
        assert steps == expected, name
    c = load_sweep(BASELINES / "c_sample_complexity.yaml", size="cpu").runs
    assert {int(r.args["eval_every"]) for r in c if r.stage != "pretrain"} == {5000}
    d = load_sweep(BASELINES / "d_domain_randomisation.yaml", size="cpu").runs
    assert {r.args["eval_envs"] for r in d} == {",".join(f"env{i}" for i in range(1, 10))}
    b = load_sweep(BASELINES / "b_transfer_3_to_4.yaml", size="cpu").runs
    assert {(r.tags["condition"], r.args["envs"]) for r in b} == {
        ("train-3", "env4"),
        ("scratch", "env1"),
        ("pretrained-3", "env1"),
    }
