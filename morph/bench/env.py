"""Benchmark: simulation throughput of one arm and of K arms, beside a NumPy kinematics floor.

Run ``python -m morph.bench env`` (``--quick`` for a short run)::

    --ns 2 3 4 8 16     link counts (arms of N links of length L)
    --k 16              arms in the vector env and in the NumPy floor
    --steps 1000        control steps per timed repeat (arm-steps for the vector env)
    --repeats 5         timed repeats; each figure is the best (fastest) repeat
    --json PATH         also write the results as JSON

For each N it prints

* ``step us``: one ``stepSimulation`` call (``SUBSTEPS`` physics substeps) of a moving arm, and
  the rates it implies (substeps/s, control steps/s);
* ``bare us``: the least an env step can cost: servo command + ``stepSimulation`` +
  ``getJointStates`` + analytic kinematics (:func:`morph.envs.kinematics.link_points`);
* ``env steps/s``: a bare :class:`morph.envs.PlanarReacherEnv` (no gymnasium wrappers) stepped
  with random actions, reset whenever an episode ends;
* ``vec shared`` / ``vec per_arm``: arm-steps/s of :class:`morph.envs.MultiMorphologyVectorEnv`
  with K arms in one PyBullet client, or one client per arm;
* ``numpy FK``: arm-steps/s of batched forward kinematics of K arms in NumPy
  (:func:`morph.envs.kinematics.batched_link_points`), a floor no simulator-backed step can beat;

and a servo table: the largest joint tracking error ``|realised - commanded|`` over 300 random
actions and the mean step time (one run, not best-of), with PyBullet's exact MLCP solver
(Dantzig, used) and its default iterative one (50 projected Gauss-Seidel iterations), and with
the force limits of :func:`morph.envs.urdf.joint_efforts` scaled by 1 (used), 0.5 and 0.25.

Times are wall-clock on the machine the command runs on. Each figure is the best of the repeats:
other processes sharing the CPU only ever slow a repeat down, so the fastest one is the least
disturbed. Compare figures from the same run only.
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from morph.bench import output_path_error
from morph.cli import HelpFormatter
from morph.envs import physics
from morph.envs.bullet import p
from morph.envs.kinematics import batched_link_points, link_points
from morph.envs.reacher import PlanarReacherEnv
from morph.envs.vector import LAYOUTS, MultiMorphologyVectorEnv
from morph.morphology import MAX_LINKS, THETA_MAX, L, Morphology

DEFAULT_NS: tuple[int, ...] = (2, 3, 4, 8, 16)
"""Link counts benchmarked by default."""

SERVO_CASES: tuple[tuple[str, float], ...] = (
    ("dantzig", 1.0),
    ("dantzig", 0.5),
    ("dantzig", 0.25),
    ("pgs50", 1.0),
)
"""Servo table rows: (solver, force-limit scale). Scale 1 is what the envs use."""


def _best_rate(run: Callable[[], float], repeats: int) -> float:
    """The best (highest) of ``repeats`` calls of ``run()``, each returning a rate."""
    return max(run() for _ in range(repeats))


def _random_actions(steps: int, shape: tuple[int, ...], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-THETA_MAX, THETA_MAX, size=(steps, *shape))  # [T, ...]


def bench_physics(n: int, steps: int, repeats: int) -> dict[str, float]:
    """Time ``stepSimulation`` alone and the bare step (command + step + read + FK)."""
    morphology = Morphology((L,) * n)
    client = physics.connect()
    try:
        arm = physics.Arm(client, morphology)
        arm.reset([0.3] * n)
        theta = _random_actions(steps, (n,), seed=n)  # [T, N]
        lengths = morphology.lengths
        step_simulation = p.stepSimulation

        def step_only() -> float:
            q = arm.angles()
            elapsed = 0.0
            for t in range(steps):
                arm.command([a + d for a, d in zip(q, theta[t].tolist(), strict=True)])
                start = time.perf_counter()
                step_simulation(physicsClientId=client)
                elapsed += time.perf_counter() - start
                q = arm.angles()
            return steps / elapsed

        def bare() -> float:
            q = arm.angles()
            start = time.perf_counter()
            for t in range(steps):
                arm.command([a + d for a, d in zip(q, theta[t].tolist(), strict=True)])
                step_simulation(physicsClientId=client)
                q = arm.angles()
                link_points(lengths, q)
            return steps / (time.perf_counter() - start)

        step_rate = _best_rate(step_only, repeats)
        bare_rate = _best_rate(bare, repeats)
    finally:
        physics.disconnect(client)
    return {
        "step_us": 1e6 / step_rate,
        "substeps_per_s": step_rate * physics.SUBSTEPS,
        "actions_per_s": step_rate,
        "bare_us": 1e6 / bare_rate,
        "bare_per_s": bare_rate,
    }


def bench_single_env(n: int, steps: int, repeats: int) -> float:
    """Steps/s of a bare ``PlanarReacherEnv`` with random actions (resets included)."""
    env = PlanarReacherEnv(Morphology((L,) * n))
    try:
        env.reset(seed=0)
        theta = _random_actions(steps, (n,), seed=n).astype(np.float32)  # [T, N]

        def run() -> float:
            start = time.perf_counter()
            for t in range(steps):
                _, _, terminated, truncated, _ = env.step(theta[t])
                if terminated or truncated:
                    env.reset()
            return steps / (time.perf_counter() - start)

        return _best_rate(run, repeats)
    finally:
        env.close()


def bench_vector_env(n: int, k: int, steps: int, repeats: int, layout: str) -> float:
    """Arm-steps/s of a ``MultiMorphologyVectorEnv`` of ``k`` arms of ``n`` links."""
    env = MultiMorphologyVectorEnv([Morphology((L,) * n)], num_envs=k, seed=0, layout=layout)
    try:
        env.reset()
        theta = _random_actions(steps, (k, n), seed=n)  # [T, K, N]

        def run() -> float:
            start = time.perf_counter()
            for t in range(steps):
                env.step(theta[t])
            return steps * k / (time.perf_counter() - start)

        return _best_rate(run, repeats)
    finally:
        env.close()


def bench_numpy_fk(n: int, k: int, steps: int, repeats: int) -> float:
    """Arm-steps/s of batched NumPy forward kinematics of ``k`` arms."""
    lengths = np.full((k, n), L)  # [K, N]
    angles = _random_actions(steps, (k, n), seed=n)  # [T, K, N]

    def run() -> float:
        start = time.perf_counter()
        for t in range(steps):
            batched_link_points(lengths, angles[t])
        return steps * k / (time.perf_counter() - start)

    return _best_rate(run, repeats)


def bench_servo(n: int, steps: int, solver: str, force_scale: float = 1.0) -> dict[str, Any]:
    """Largest tracking error and step time of the position servos.

    Args:
        n: link count (links of length L).
        steps: random control steps.
        solver: ``"dantzig"`` (the envs' exact solver) or ``"pgs50"`` (PyBullet's default).
        force_scale: multiplies every joint's force limit (1: the URDF effort limits).
    """
    morphology = Morphology((L,) * n)
    client = physics.connect()
    try:
        if solver == "pgs50":
            with physics._quiet_stdout():
                p.setPhysicsEngineParameter(
                    constraintSolverType=p.CONSTRAINT_SOLVER_LCP_SI,
                    numSolverIterations=50,
                    physicsClientId=client,
                )
        arm = physics.Arm(client, morphology)
        arm._forces = [f * force_scale for f in arm._forces]
        rng = np.random.default_rng(n)
        q = rng.uniform(-np.pi, np.pi, size=n).tolist()
        arm.reset(q)
        worst = 0.0
        elapsed = 0.0
        for _ in range(steps):
            target = [a + d for a, d in zip(q, rng.uniform(-THETA_MAX, THETA_MAX, n), strict=True)]
            arm.command(target)
            start = time.perf_counter()
            physics.step(client)
            elapsed += time.perf_counter() - start
            q = arm.angles()
            worst = max(worst, max(abs(a - b) for a, b in zip(q, target, strict=True)))
    finally:
        physics.disconnect(client)
    return {
        "solver": solver,
        "force_scale": force_scale,
        "max_error_rad": worst,
        "step_us": 1e6 * elapsed / steps,
    }


def run(ns: Sequence[int], k: int, steps: int, repeats: int) -> dict[str, Any]:
    """Run every measurement; returns the results (see the module docstring)."""
    rows = []
    for n in ns:
        row: dict[str, Any] = {"n_links": n}
        row.update(bench_physics(n, steps, repeats))
        row["env_steps_per_s"] = bench_single_env(n, steps, repeats)
        for layout in LAYOUTS:
            row[f"vec_{layout}_arm_steps_per_s"] = bench_vector_env(
                n, k, max(1, steps // k), repeats, layout
            )
        row["numpy_fk_arm_steps_per_s"] = bench_numpy_fk(n, k, steps, repeats)
        rows.append(row)
    servo = []
    for n in ns:
        for solver, scale in SERVO_CASES:
            servo.append({"n_links": n, **bench_servo(n, min(steps, 300), solver, scale)})
    return {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "python": platform.python_version(),
        "k": k,
        "steps": steps,
        "repeats": repeats,
        "substeps": physics.SUBSTEPS,
        "physics_dt": physics.PHYSICS_DT,
        "rows": rows,
        "servo": servo,
    }


def format_results(results: dict[str, Any]) -> str:
    """The printed tables."""
    k = results["k"]
    lines = [
        f"morph.bench env  {results['date']}  {results['machine']}  python {results['python']}",
        f"{results['substeps']} substeps of {results['physics_dt']:.6f} s per action; "
        f"best of {results['repeats']} repeats of {results['steps']} steps",
        "",
        f"{'N':>3}{'step us':>9}{'substeps/s':>12}{'actions/s':>11}{'bare us':>9}"
        f"{'env steps/s':>13}{f'vec shared K={k}':>17}{f'vec per_arm K={k}':>18}"
        f"{f'numpy FK K={k}':>15}",
    ]
    for r in results["rows"]:
        lines.append(
            f"{r['n_links']:>3}{r['step_us']:>9.1f}{r['substeps_per_s']:>12,.0f}"
            f"{r['actions_per_s']:>11,.0f}{r['bare_us']:>9.1f}{r['env_steps_per_s']:>13,.0f}"
            f"{r['vec_shared_arm_steps_per_s']:>17,.0f}{r['vec_per_arm_arm_steps_per_s']:>18,.0f}"
            f"{r['numpy_fk_arm_steps_per_s']:>15,.0f}"
        )
    lines += ["", "(vec and numpy FK columns: arm-steps/s)", ""]
    lines.append(f"{'N':>3}{'solver':>9}{'force':>7}{'max servo error rad':>21}{'step us':>9}")
    for s in results["servo"]:
        lines.append(
            f"{s['n_links']:>3}{s['solver']:>9}{s['force_scale']:>7.2f}"
            f"{s['max_error_rad']:>21.2e}{s['step_us']:>9.1f}"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="python -m morph.bench env",
        description=__doc__.split("\n")[0],
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--ns",
        type=int,
        nargs="+",
        default=list(DEFAULT_NS),
        metavar="N",
        help=f"link counts (arms of N links of length L) (default: {' '.join(map(str, DEFAULT_NS))})",
    )
    parser.add_argument(
        "--k", type=int, default=16, help="arms in the vector env and in the NumPy floor"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="control steps per timed repeat (default: 1000, 200 with --quick)",
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="timed repeats; each figure is the fastest (default: 5, 1 with --quick)",
    )
    parser.add_argument("--quick", action="store_true", help="short run (200 steps, 1 repeat)")
    parser.add_argument(
        "--json",
        default=None,
        metavar="PATH",
        help="also write the results as JSON to PATH (default: none)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the tables; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    steps = args.steps if args.steps is not None else (200 if args.quick else 1000)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 5)
    for name, value in (("--steps", steps), ("--repeats", repeats), ("--k", args.k)):
        if value < 1:
            parser.error(f"{name} must be a positive integer; got {value}")
    for n in args.ns:
        if not 1 <= n <= MAX_LINKS:
            parser.error(f"--ns values must lie in [1, {MAX_LINKS}]; got {n}")
    if args.json and (problem := output_path_error(args.json)):
        parser.error(f"--json: {problem}")
    results = run(args.ns, args.k, steps, repeats)
    print(format_results(results))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(results, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
