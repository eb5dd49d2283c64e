"""Throughput of the push-by-strike environment against raw batched ``mjx.step``, for each MJX
implementation.

For each implementation (under Warp, each of --warp-graph-modes), case and batch size: compile
time of a jitted rollout, strikes/s and physics steps/s of a random policy through
``mjx_strike.envs.rollout``, and raw ``mjx.step`` steps/s of the same models and batch in the same
run (driving the same strike motion, and with everything at rest), with the ratios, and the
contacts in effect and Warp's solver iterations at the end of that strike motion. The cases: the
low-level task, the global task without and with its height map, and both tasks with the whole arm
striking (``EnvConfig(robot="arm")``) instead of the tip. The implementations run one after the
other in one process on one device. Prints a table (with Warp's speed-up over JAX where both ran)
and writes the results, the command, the device and the package versions to --out, after every
row, with its provenance (command, commit, machine, package versions). Every measured row is also
logged beside --out (NAME.rows.jsonl, removed when the run completes): a run cut short (a time
limit, a fault) continues with --resume, which keeps the rows logged by the same settings on the
same kind of device with the same package versions and times only the missing ones (--restart
starts over); each row records when it was measured. With --vector-api, each row also times the
same batch stepped one strike a call through the Gymnasium vector API (``mjx_strike.gym``), with
its ratio to the rollout: what the API costs a user's trainer.

    python benchmarks/bench.py --impl jax warp --num-envs 2048 8192 32768 --out bench.json
    python benchmarks/bench.py --impl jax warp --num-envs 2048 8192 32768 --out bench.json --resume
    python benchmarks/bench.py --cases lowlevel global --num-envs 2048 32768 --vector-api --out vector.json
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import shlex
import sys
import time
from pathlib import Path

import jax

from mjx_strike import (
    EnvConfig,
    StrikeEnv,
    flags,
    provenance,
    random_policy,
    rollout,
    serialization,
    work_log,
    xla_setup,
)
from mjx_strike.envs.wrappers import vmap_with_axes
from mjx_strike.files import check_outputs, write_json
from mjx_strike.sim.mjx_backend import check_impl, data_batch_axes, mjx
from mjx_strike.sim.options import DEFAULT_WARP_GRAPH_MODE, IMPLS, INTEGRATORS, WARP_GRAPH_MODES
from mjx_strike.termination import sigterm_as_interrupt

jax.config.update("jax_default_matmul_precision", "highest")

CASES = ("lowlevel", "global-nomap", "global", "arm-lowlevel", "arm-global")
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130
ROWS_KIND = "mjx_strike.benchmarks.bench.rows"


def time_call(fn, *args, repeats=3):
    """The best of ``repeats`` wall-clock times of ``fn(*args)``, and its last output."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        output = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best, output


def vector_api_rate(config: EnvConfig, num_envs: int, strikes: int, repeats: int = 3) -> tuple[float, float]:
    """Strikes/s of the same batch stepped one strike a call through the Gymnasium vector API
    (``mjx_strike.gym``), actions made on the device beforehand, and the first call's seconds
    (its compile)."""
    from mjx_strike.gym.vector import StrikeVectorEnv

    env = StrikeVectorEnv(num_envs, **{field.name: getattr(config, field.name) for field in dataclasses.fields(config)})
    env.reset(seed=0)
    actions = jax.random.randint(jax.random.PRNGKey(4), (strikes, num_envs), 0, env.single_action_space.n)
    actions = [actions[t] for t in range(strikes)]
    start = time.perf_counter()
    jax.block_until_ready(env.step(actions[0]))
    compile_s = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for action in actions:
            outputs = env.step(action)
        jax.block_until_ready(outputs)
        best = min(best, time.perf_counter() - start)
    env.close()
    return num_envs * strikes / best, compile_s


def bench_one(impl, case, num_envs, strikes, warp_graph_mode=DEFAULT_WARP_GRAPH_MODE, integrator=EnvConfig.integrator,
              vector_api=False):
    row_start = time.perf_counter()
    robot = "arm" if case.startswith("arm-") else "tip"
    task = case.removeprefix("arm-").removesuffix("-nomap")
    config = EnvConfig(
        task=task,
        render_heightmap=case == "global",
        impl=impl,
        robot=robot,
        warp_graph_mode=warp_graph_mode,
        integrator=integrator,
    )
    env = StrikeEnv(config)
    policy = random_policy(env.num_actions)
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    state = jax.jit(env.reset)(keys)

    @jax.jit
    def run(state, key):
        state, transitions = rollout(env, policy, None, state, key, strikes)
        return state, transitions.reward

    start = time.perf_counter()
    compiled = run.lower(state, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - start
    seconds, _ = time_call(compiled, state, jax.random.PRNGKey(2))
    strikes_per_s = num_envs * strikes / seconds
    physics_per_s = strikes_per_s * env.substeps_per_strike

    # Raw physics, two baselines on the same batch and per-environment models: one strike's motion
    # (tip start and servo commands from the environment's own decoding, outside the timing),
    # which isolates the environment's logic; and the objects at rest with the tip home, which
    # shows what pushing costs the solver.
    substeps = strikes * env.substeps_per_strike
    actions = jax.random.randint(jax.random.PRNGKey(3), (num_envs,), 0, env.num_actions)
    data_axes = data_batch_axes(state.data)

    def commands(params, data, action):
        data, ctrls, _, _ = env.strike_commands(params, data, action)
        return data, ctrls

    start_data, ctrls = jax.jit(vmap_with_axes(commands, (0, data_axes, 0), (data_axes, 0)))(
        state.params, state.data, actions
    )

    def strike_motion(params, data, ctrls):
        model = env.model_for(params)
        body = lambda d, c: (mjx.step(model, d.replace(ctrl=c)), None)
        return jax.lax.scan(body, data, ctrls)[0]

    def at_rest(params, data):
        model = env.model_for(params)
        body = lambda d, _: (mjx.step(model, d), None)
        return jax.lax.scan(body, data, None, length=substeps)[0].qpos

    raw_strike = jax.jit(vmap_with_axes(strike_motion, (0, data_axes, 0), data_axes))
    raw_rest = jax.jit(vmap_with_axes(at_rest, (0, data_axes), 0))
    start = time.perf_counter()
    raw_strike = raw_strike.lower(state.params, start_data, ctrls).compile()
    raw_compile_s = time.perf_counter() - start
    raw_rest = raw_rest.lower(state.params, state.data).compile()
    raw_seconds, struck = time_call(raw_strike, state.params, start_data, ctrls)
    raw_per_s = num_envs * env.substeps_per_strike / raw_seconds
    rest_per_s = num_envs * substeps / time_call(raw_rest, state.params, state.data)[0]
    vector_rate = vector_compile_s = None
    if vector_api:
        del state, start_data  # the vector environment holds a batch of its own
        vector_rate, vector_compile_s = vector_api_rate(config, num_envs, strikes)
    return {
        "impl": impl,
        "warp_graph_mode": env.config.warp_graph_mode if impl == "warp" else None,
        "case": case,
        "integrator": integrator,
        "task": task,
        "robot": robot,
        "heightmap": case == "global",
        "num_envs": num_envs,
        "strikes": strikes,
        "substeps_per_strike": env.substeps_per_strike,
        "compile_s": compile_s,
        "raw_compile_s": raw_compile_s,
        "rollout_s": seconds,
        "strikes_per_s": strikes_per_s,
        "physics_steps_per_s": physics_per_s,
        "raw_physics_steps_per_s": raw_per_s,
        "ratio_to_raw": physics_per_s / raw_per_s,
        "raw_at_rest_physics_steps_per_s": rest_per_s,
        "ratio_to_raw_at_rest": physics_per_s / rest_per_s,
        "ms_per_batched_physics_step": 1e3 * seconds / (strikes * env.substeps_per_strike),
        "vector_api_strikes_per_s": vector_rate,
        "vector_api_compile_s": vector_compile_s,
        "vector_api_ratio_to_rollout": None if vector_rate is None else vector_rate / strikes_per_s,
        # What the solver faced at the end of the raw strike motion, per environment (MJX-JAX
        # does not count its solver's iterations).
        "active_contacts_per_env": active_contacts(impl, struck, num_envs),
        "solver_iterations_per_env": (float(jax.numpy.mean(struck._impl.solver_niter)) if impl == "warp" else None),
        # Everything the row cost, building and compiling included: what a rerun must budget.
        "row_wall_s": time.perf_counter() - row_start,
        "measured_at": provenance.now(),
    }


def active_contacts(impl, data, num_envs) -> float:
    """Mean contacts in effect per environment: MuJoCo Warp counts the contacts it generated;
    MJX-JAX holds every candidate contact, in effect where its distance is below zero."""
    if impl == "warp":
        return float(jax.numpy.sum(data._impl.nacon)) / num_envs
    return float(jax.numpy.sum(data._impl.contact.dist < 0)) / num_envs


def row_key(impl, mode, case, num_envs) -> tuple:
    return impl, mode if impl == "warp" else None, case, num_envs


def implementation(row) -> str:
    mode = row.get("warp_graph_mode")
    return row["impl"] if mode is None else f"{row['impl']}/{mode}"


def format_table(results) -> str:
    lines = [
        f"{'impl':12s} {'case':13s} {'envs':>6s} {'compile s':>9s} {'strikes/s':>10s} {'phys/s':>11s} "
        f"{'raw/s':>11s} {'ratio':>5s} {'rest/s':>11s} {'ms/step':>7s} {'contacts':>8s} {'iters':>5s} {'vs jax':>6s} "
        f"{'vector/s':>10s} {'v/roll':>6s}"
    ]
    jax_rate = {(r["case"], r["num_envs"]): r["strikes_per_s"] for r in results if r["impl"] == "jax"}

    def shown(value, spec, width):
        return f"{'-':>{width}}" if value is None else f"{value:{width}{spec}}"

    for r in results:
        base = jax_rate.get((r["case"], r["num_envs"]))
        speedup = f"{r['strikes_per_s'] / base:5.1f}x" if base and r["impl"] != "jax" else "     -"
        lines.append(
            f"{implementation(r):12s} {r['case']:13s} {r['num_envs']:6d} {r['compile_s']:9.1f} "
            f"{r['strikes_per_s']:10.0f} "
            f"{r['physics_steps_per_s']:11.0f} {shown(r['raw_physics_steps_per_s'], '.0f', 11)} "
            f"{shown(r['ratio_to_raw'], '.2f', 5)} {shown(r['raw_at_rest_physics_steps_per_s'], '.0f', 11)} "
            f"{r['ms_per_batched_physics_step']:7.2f} {shown(r.get('active_contacts_per_env'), '.1f', 8)} "
            f"{shown(r.get('solver_iterations_per_env'), '.1f', 5)} {speedup} "
            f"{shown(r.get('vector_api_strikes_per_s'), '.0f', 10)} "
            f"{shown(r.get('vector_api_ratio_to_rollout'), '.2f', 6)}"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = flags.Parser(prog="bench.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--impl", nargs="+", default=["jax"], choices=IMPLS, help="MJX implementations to time")
    parser.add_argument(
        "--warp-graph-modes",
        nargs="+",
        default=[DEFAULT_WARP_GRAPH_MODE],
        choices=WARP_GRAPH_MODES,
        help="with warp: the CUDA graph modes to time, each as its own rows",
    )
    parser.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192, 32768], help="batch sizes to time")
    parser.add_argument("--strikes", type=int, default=4, help="strikes per timed rollout")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES, help="what to time")
    parser.add_argument(
        "--integrator", default=EnvConfig.integrator, choices=INTEGRATORS, help="the physics integrator"
    )
    parser.add_argument("--vector-api", action="store_true",
                        help="also time each batch stepped through the Gymnasium vector API (needs the gym extra)")
    parser.add_argument("--out", type=Path, default=None, help="JSON file for the results, rewritten after every row")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows an interrupted run of the same settings logged beside --out, time the rest")
    parser.add_argument("--restart", action="store_true", help="start over, dropping the rows such a run logged")
    return parser


def main(argv=None):
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_request:
        return exit_request.code
    with sigterm_as_interrupt():
        return run(args, argv)


def run(args, argv) -> int:
    source = provenance.git_state()  # the code that is timed, whatever the checkout becomes
    device = jax.devices()[0]
    settings = {
        "impl": args.impl,
        "warp_graph_modes": args.warp_graph_modes,
        "cases": args.cases,
        "num_envs": args.num_envs,
        "strikes": args.strikes,
        "integrator": args.integrator,
        "vector_api": args.vector_api,
    }
    versions = provenance.package_versions()
    identity = {"settings": settings, "device": device.device_kind, "versions": versions}
    log_path = work_log.log_path(args.out, "rows") if args.out else None
    try:
        if min(args.num_envs) < 1 or args.strikes < 1:
            raise ValueError("--num-envs and --strikes must be positive")
        if (args.resume or args.restart) and not args.out:
            raise ValueError("--resume and --restart need --out, the file to continue")
        for impl in args.impl:
            check_impl(impl)
        if args.vector_api and importlib.util.find_spec("gymnasium") is None:
            raise ValueError('--vector-api needs Gymnasium: pip install -e ".[gym]"')
        results = []
        if args.out:
            results = work_log.finished_items(log_path, ROWS_KIND, identity, "rows", args.resume, args.restart)
            check_outputs([args.out, log_path])
    except (ValueError, OSError, work_log.WorkLogError) as error:
        print(f"bench.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    if "warp" in args.impl:
        xla_setup.allocate_gpu_memory_on_demand()
    modes = {impl: args.warp_graph_modes if impl == "warp" else [DEFAULT_WARP_GRAPH_MODE] for impl in args.impl}
    command = " ".join(["python benchmarks/bench.py", *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
    header = {
        "settings": settings,
        "device": device.device_kind,
        "platform": device.platform,
        "provenance": serialization.to_json(provenance.stamp(command, source=source)),
    }
    log = work_log.WorkLog(log_path, ROWS_KIND, identity, keep=bool(results), about=command) if args.out else None
    measured = {row_key(r["impl"], r["warp_graph_mode"], r["case"], r["num_envs"]) for r in results}
    planned = [
        (impl, mode, case, n)
        for impl in args.impl
        for mode in modes[impl]
        for case in args.cases
        for n in args.num_envs
        if row_key(impl, mode, case, n) not in measured
    ]
    try:
        for impl, mode, case, n in planned:
            row = bench_one(impl, case, n, args.strikes, mode, args.integrator, args.vector_api)
            row["device"] = device.device_kind
            results.append(row)
            print(json.dumps(row), flush=True)
            if args.out:
                log(row)
                write_json(args.out, {**header, "results": results})
    except KeyboardInterrupt:
        if log is None:
            print("\ninterrupted", file=sys.stderr)
        else:
            log.close()
            print(f"\ninterrupted: {len(results)} rows kept in {log.path}; the same command with --resume goes on",
                  file=sys.stderr)
        return EXIT_INTERRUPTED
    if log is not None:
        log.remove()
    print(f"\n{header['device']} ({header['platform']}); {command}")
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
