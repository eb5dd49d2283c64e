"""Mutation testing: plant behaviour-level bugs one at a time and check that the tests catch them.

Each mutation is an exact text substitution in one source file, with the test files that touch
the changed code. For each, the repository is copied to a temporary directory, the substitution
is applied there, and ``python -m pytest -q -x <tests>`` runs in the copy with ``PYTHONPATH``
pointing at it (checked: the copy's package is the one imported, not an installed one). A
mutation whose text no longer matches its source file is reported as an error.

    python tools/mutate.py            # every mutation, then a table
    python tools/mutate.py --list     # the mutations and their tests
    python tools/mutate.py --only NAME [--only NAME ...]

Exit status 0 when every mutation was caught, 1 otherwise. Slow (minutes: several mutations
compile MJX programs), so it is not part of CI.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mjx_strike import flags  # noqa: E402

SKIP = shutil.ignore_patterns(".git", ".venv", "venv", "__pycache__", ".pytest_cache", ".ruff_cache", "*.egg-info")


@dataclasses.dataclass(frozen=True)
class Mutation:
    name: str
    description: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS = (
    # ------------------------------------------------------------------ rules and the engines
    Mutation(
        "contact-by-facing",
        "contact point chosen by how squarely it faces the push, not the lowest torque",
        "mjx_strike/core/strike.py",
        "score = jnp.round(torque / 1e-7) * 4.0 + facing",
        "score = facing",
        ("tests/test_strike.py",),
    ),
    Mutation(
        "twin-heightmap-transposed",
        "the plain-MuJoCo twin's height map transposed",
        "mjx_strike/envs/mujoco_twin.py",
        "        return jax.tree.map(np.asarray, obs)\n",
        "        obs = jax.tree.map(np.asarray, obs)\n"
        "        if isinstance(obs, dict) and \"heightmap\" in obs:\n"
        "            obs[\"heightmap\"] = obs[\"heightmap\"].transpose(1, 0, 2)\n"
        "        return obs\n",
        ("tests/test_mujoco_twin.py", "tests/test_strike_env_global.py"),
    ),
    Mutation(
        "mjx-executes-blocked",
        "the MJX environment executes strikes whose start lies on an obstacle",
        "mjx_strike/envs/strike_env.py",
        "executed = decoded.reachable & ~blocked",
        "executed = decoded.reachable",
        ("tests/test_strike_env_global.py",),
    ),
    Mutation(
        "autoreset-keeps-return",
        "auto-reset keeps the finished episode's return",
        "mjx_strike/envs/wrappers.py",
        '"episode_return": pick(fresh.info["episode_return"], state.info["episode_return"]),',
        '"episode_return": state.info["episode_return"],',
        ("tests/test_wrappers.py", "tests/test_strike_env.py"),
    ),
    # ---------------------------------------------------------------------------- learning
    Mutation(
        "online-bootstrap",
        "double-DQN bootstrap valued by the online network instead of the target network",
        "mjx_strike/agent/dqn.py",
        'network, network_variables(train_state.target_params, train_state.target_batch_stats), batch["next_obs"]',
        'network, online_variables(train_state), batch["next_obs"]',
        ("tests/test_dqn.py",),
    ),
    Mutation(
        "eval-tracks-last-episode",
        "the training evaluation tracks the last episode instead of the first",
        "mjx_strike/agent/train.py",
        'active = ~tracker["finished"]',
        'active = jnp.ones_like(tracker["finished"])',
        ("tests/test_train.py",),
    ),
    Mutation(
        "eval-not-gathered",
        "sharded evaluation results not gathered across devices",
        "mjx_strike/agent/train.py",
        "_summarise(state, outputs, sharding.gathered(tracker, axis_name), learn_metrics_shape)",
        "_summarise(state, outputs, tracker, learn_metrics_shape)",
        ("tests/test_sharding.py",),
    ),
    # ------------------------------------------------------------ decision makers: A*
    Mutation(
        "astar-collision-free-cost",
        "A* charges no collision cost: paths cut through the obstacles' radii",
        "mjx_strike/decision/astar.py",
        "            new_cost = cost_here + length + edge_collision\n",
        "            new_cost = cost_here + length\n",
        ("tests/test_astar.py", "tests/test_planner.py"),
    ),
    Mutation(
        "astar-no-margin",
        "A* keeps its nodes anywhere on the table, not inside the margin",
        "mjx_strike/decision/astar.py",
        "    limit = half_extent - margin + 1e-12\n",
        "    limit = half_extent + 1e-12\n",
        ("tests/test_astar.py", "tests/test_planner.py"),
    ),
    Mutation(
        "astar-greedy-heuristic",
        "A* weighs its heuristic five times: fast, no longer optimal",
        "mjx_strike/decision/astar.py",
        "heapq.heappush(frontier, (new_cost + remaining, -new_cost, pushes, child))",
        "heapq.heappush(frontier, (new_cost + 5 * remaining, -new_cost, pushes, child))",
        ("tests/test_astar.py",),
    ),
    Mutation(
        "planner-no-clearance",
        "the planner drops its clearance: collision radii as the paper's",
        "mjx_strike/decision/planner.py",
        "    centers, radii = collision_model(scene, config.clearance)",
        "    centers, radii = collision_model(scene)",
        ("tests/test_planner.py",),
    ),
    # ----------------------------------------------------- decision makers: the lookahead
    Mutation(
        "lookahead-no-progress",
        "the lookahead scores no progress along its guide",
        "mjx_strike/decision/lookahead.py",
        "                reward = struck.score.reward + scale * progress\n",
        "                reward = struck.score.reward\n",
        ("tests/test_lookahead.py",),
    ),
    Mutation(
        "lookahead-relief-ignored",
        "a stalled lookahead decision never relaxes its obstacle penalties",
        "mjx_strike/decision/lookahead.py",
        "        scores = scores + relief\n",
        "        scores = scores + 0.0 * relief\n",
        ("tests/test_lookahead.py",),
    ),
    Mutation(
        "lookahead-striker-aims-at-the-goal",
        "the striker proposer aims at the scene's goal instead of the path ahead",
        "mjx_strike/decision/lookahead.py",
        "            aim = along(self.striker_aim)\n",
        "            aim = guide[-1]\n",
        ("tests/test_lookahead.py",),
    ),
    Mutation(
        "lookahead-unexecutable-first-strike",
        "the lookahead may choose a first strike the arm cannot make",
        "mjx_strike/decision/lookahead.py",
        "reward = jnp.where(struck.executed | (step > 0), reward, -jnp.inf)",
        "reward = jnp.where(True, reward, -jnp.inf)",
        ("tests/test_lookahead.py",),
    ),
    # --------------------------------------------------------- decision makers: the shield
    Mutation(
        "shield-budget-per-strike",
        "the shield budgets each strike's own move instead of the episode's",
        "mjx_strike/decision/shield.py",
        "        clear = playable & inside & (from_start <= self.config.threshold)",
        "        clear = playable & inside & (moved <= self.config.threshold)",
        ("tests/test_shield.py",),
    ),
    Mutation(
        "shield-no-edge-veto",
        "the shield lets strikes towards the table's edge through",
        "mjx_strike/decision/shield.py",
        "            inside = inside & ~struck.score.out_of_bounds\n",
        "            inside = jnp.ones((), bool)\n",
        ("tests/test_shield.py",),
    ),
    Mutation(
        "shield-plays-the-favourite",
        "the shield plays the agent's favourite whatever it predicts",
        "mjx_strike/decision/shield.py",
        "        order = [i for i in range(len(candidates)) if clear[i]]\n",
        "        order = [0] if len(candidates) else []\n",
        ("tests/test_shield.py",),
    ),
    Mutation(
        "edge-guard-ignores-obstacles",
        "near the edge the guard keeps the striker's order among strikes that shove an obstacle",
        "mjx_strike/decision/shield.py",
        "        clear = kept & (from_start <= self.config.threshold)\n",
        "        clear = kept\n",
        ("tests/test_shield.py",),
    ),
    Mutation(
        "prediction-ignores-divergence",
        "a simulated strike whose physics blew up counts as playable",
        "mjx_strike/decision/prediction.py",
        "            stable=~env.diverged(data),\n",
        "            stable=jnp.ones((), bool),\n",
        ("tests/test_shield.py", "tests/test_lookahead.py"),
    ),
    # ------------------------------------------------------------- the Gymnasium vector API
    Mutation(
        "vector-final-obs-is-the-fresh-one",
        "the vector API reports the fresh episode's observation as the one the strike reached",
        "mjx_strike/gym/vector.py",
        '        "final_obs": state.final_obs,\n',
        '        "final_obs": state.obs,\n',
        ("tests/test_strike_env.py",),
    ),
    Mutation(
        "vector-limit-does-not-truncate",
        "the vector API's episodes at the strike limit are neither terminated nor truncated",
        "mjx_strike/gym/vector.py",
        "    truncated = state.truncated | ~state.valid\n",
        "    truncated = ~state.valid\n",
        ("tests/test_strike_env.py",),
    ),
    Mutation(
        "vector-seed-ignored",
        "the vector API starts every reset from the same key whatever its seed",
        "mjx_strike/gym/vector.py",
        "            return jax.random.split(jax.random.PRNGKey(int(seed)), self.num_envs)\n",
        "            return jax.random.split(jax.random.PRNGKey(0), self.num_envs)\n",
        ("tests/test_strike_env.py",),
    ),
    # ------------------------------------------------------------- the evaluation harness
    Mutation(
        "apd-zero",
        "per-scene APD forced to 0",
        "mjx_strike/evaluation/episodes.py",
        "            apd=metrics.positional_disturbance(self.start_obstacles[:, :2], obstacles[:, :2]),\n",
        "            apd=0.0,\n",
        ("tests/test_episodes.py", "tests/test_metrics.py"),
    ),
    Mutation(
        "waypoints-skip-to-the-goal",
        "the A* framework's striker aims at the goal alone, skipping the planned path",
        "mjx_strike/evaluation/frameworks.py",
        "        reason = strike_towards_waypoints(episode, decider, plan.waypoints)\n",
        "        reason = strike_towards_waypoints(episode, decider, plan.waypoints[-1:])\n",
        ("tests/test_episodes.py",),
    ),
    Mutation(
        "no-executable-fallback",
        "a ranked policy's blocked favourite is played instead of its best executable strike",
        "mjx_strike/evaluation/episodes.py",
        "        if not self.config.executable_fallback or ranked is None:\n",
        "        if True:\n",
        ("tests/test_episodes.py",),
    ),
    Mutation(
        "out-of-bounds-goes-on",
        "an episode goes on after the target left the table",
        "mjx_strike/evaluation/episodes.py",
        "    if outcome.out_of_bounds:\n        return f\"the target left the table at strike {strike_number}\"\n",
        "",
        ("tests/test_episodes.py", "tests/test_evaluate_cli.py"),
    ),
    Mutation(
        "collision-free-ignores-disturbance",
        "collision-free success counts every success",
        "mjx_strike/evaluation/records.py",
        "        return self.success and not self.disturbed(threshold)\n",
        "        return self.success\n",
        ("tests/test_metrics.py", "tests/test_episodes.py"),
    ),
    Mutation(
        "means-pool-the-episodes",
        "figures averaged over episodes, not over scenes of per-scene means",
        "mjx_strike/evaluation/metrics.py",
        "        scene_means = [np.mean([value(record) for record in group]) for _, group in scenes]\n",
        "        scene_means = [value(record) for record in records]\n",
        ("tests/test_metrics.py",),
    ),
    Mutation(
        "rate-interval-ignores-replicas",
        "rates' intervals count every replica as an independent trial",
        "mjx_strike/evaluation/metrics.py",
        "    design_effect = min(max(design_effect, 1.0), float(replicas))\n",
        "    design_effect = 1.0\n",
        ("tests/test_metrics.py",),
    ),
    Mutation(
        "replica-zero-perturbed",
        "replica 0 is perturbed too, not the scene as written",
        "mjx_strike/scene/replicas.py",
        "    if index == 0:\n        return scene\n",
        "",
        ("tests/test_replicas.py",),
    ),
    Mutation(
        "replicas-ignore-their-index",
        "every replica of a scene is the same perturbation",
        "mjx_strike/scene/replicas.py",
        "candidate = _draw(scene, replica_seed(scene.name, index, draw), defaults, perturbation)",
        "candidate = _draw(scene, replica_seed(scene.name, 1, draw), defaults, perturbation)",
        ("tests/test_replicas.py",),
    ),
    Mutation(
        "replicas-keep-the-physics",
        "replicas leave friction and masses unscaled",
        "mjx_strike/scene/replicas.py",
        "    return float(value * (1.0 + rng.uniform(-perturbation.physics, perturbation.physics)))\n",
        "    return float(value)\n",
        ("tests/test_replicas.py",),
    ),
    # ---------------------------------------------------------------- several processes
    Mutation(
        "processes-train-apart",
        "each process of a multi-process run trains alone, on a mesh of its own devices",
        "mjx_strike/agent/sharding.py",
        "return Mesh(jax.devices()[:devices], (DEVICE_AXIS,))",
        "return Mesh(jax.local_devices()[:devices], (DEVICE_AXIS,))",
        ("tests/test_processes.py",),
    ),
)


def copy_repository(destination: Path) -> Path:
    copy = destination / "repo"
    shutil.copytree(ROOT, copy, ignore=SKIP)
    return copy


def apply(mutation: Mutation, repo: Path) -> str | None:
    """Plant ``mutation`` in ``repo``; an error message when its text does not match exactly once."""
    path = repo / mutation.path
    if not path.is_file():
        return f"{mutation.path} does not exist"
    text = path.read_text()
    count = text.count(mutation.old)
    if count != 1:
        return f"the text to replace occurs {count} times in {mutation.path} (expected once)"
    path.write_text(text.replace(mutation.old, mutation.new))
    return None


def environment(repo: Path) -> dict:
    paths = [str(repo)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    env.pop("PYTEST_ADDOPTS", None)
    return env


def imported_from(repo: Path, env: dict) -> Path:
    probe = subprocess.run(
        [sys.executable, "-c", "import mjx_strike; print(mjx_strike.__file__)"],
        cwd=repo, env=env, capture_output=True, text=True, check=True,
    )
    return Path(probe.stdout.strip()).resolve()


def first_failure(output: str) -> str:
    match = re.search(r"^FAILED (\S+)", output, re.MULTILINE) or re.search(r"^ERROR (\S+)", output, re.MULTILINE)
    return match.group(1) if match else "(pytest failed; see its output)"


def run(mutation: Mutation, verbose: bool) -> dict:
    began = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mutate-") as scratch:
        repo = copy_repository(Path(scratch))
        error = apply(mutation, repo)
        if error:
            return {"result": "ERROR", "detail": error, "seconds": time.perf_counter() - began}
        env = environment(repo)
        package = imported_from(repo, env)
        if repo.resolve() not in package.parents:
            return {"result": "ERROR", "detail": f"the copy imports mjx_strike from {package}",
                    "seconds": time.perf_counter() - began}
        finished = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *mutation.tests],
            cwd=repo, env=env, capture_output=True, text=True,
        )
        if verbose:
            print(finished.stdout[-4000:], finished.stderr[-2000:], sep="\n")
    seconds = time.perf_counter() - began
    if finished.returncode == 0:
        return {"result": "SURVIVED", "detail": "every test passed", "seconds": seconds}
    if finished.returncode == 1:
        return {"result": "caught", "detail": first_failure(finished.stdout), "seconds": seconds}
    return {"result": "ERROR", "detail": f"pytest exited with {finished.returncode}: "
            + (finished.stdout + finished.stderr).strip().splitlines()[-1:][0], "seconds": seconds}


def table(rows) -> str:
    header = ("mutation", "tests run", "result", "by / why", "s")
    lines = [header] + [
        (m.name, " ".join(Path(t).name for t in m.tests), r["result"], r["detail"], f"{r['seconds']:.0f}")
        for m, r in rows
    ]
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    out = ["| " + " | ".join(cell.ljust(w) for cell, w in zip(line, widths)) + " |" for line in lines]
    out.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(out)


def main(argv=None) -> int:
    parser = flags.Parser(prog="mutate.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--list", action="store_true", help="list the mutations and their tests")
    parser.add_argument("--only", action="append", metavar="NAME", help="run only this mutation (repeatable)")
    parser.add_argument("--verbose", action="store_true", help="print the tail of each pytest run")
    args = parser.parse_args(argv)
    names = {m.name for m in MUTATIONS}
    if args.only and not set(args.only) <= names:
        parser.error(f"unknown mutation(s) {sorted(set(args.only) - names)}; known: {sorted(names)}")
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    if args.list:
        for m in chosen:
            print(f"{m.name}: {m.description}\n    {m.path}; tests: {' '.join(m.tests)}")
        return 0
    rows = []
    for m in chosen:
        print(f"{m.name} ...", flush=True)
        rows.append((m, run(m, args.verbose)))
        print(f"    {rows[-1][1]['result']}: {rows[-1][1]['detail']}", flush=True)
    print(table(rows))
    return 0 if all(r["result"] == "caught" for _, r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
