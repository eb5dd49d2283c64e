"""Throughput of the push-by-strike environment against raw batched ``mjx.step``, for each MJX
implementation.

For each implementation, task and batch size: compile time of a jitted rollout, strikes/s and
physics steps/s of a random policy through ``mjx_strike.envs.rollout``, and raw ``mjx.step``
steps/s of the same models and batch in the same run (driving the same strike motion, and with
everything at rest), with the ratios. The implementations run one after the other in one process
on one device. Prints a table (with Warp's speed-up over JAX where both ran) and writes the
results, the command, the device and the package versions to --out.

    python benchmarks/bench.py --impl jax warp --num-envs 2048 8192 32768 --out bench.json
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import platform
import sys
import time

import jax
import jax.numpy as jnp

from mjx_strike import EnvConfig, StrikeEnv, random_policy, rollout
from mjx_strike.core import kinematics
from mjx_strike.core import strike as strike_lib
from mjx_strike.core.poses import free_joint_qpos, planar_poses
from mjx_strike.envs.mujoco_twin import ARM_SOLVER_ITERATIONS
from mjx_strike.envs.wrappers import vmap_with_axes
from mjx_strike.files import atomic_path, check_writable
from mjx_strike.sim import model as model_lib
from mjx_strike.sim.mjx_backend import IMPLS, check_impl, data_batch_axes, mjx, quiet_line_search

jax.config.update("jax_default_matmul_precision", "highest")

CASES = ("lowlevel", "global-nomap", "global", "arm")
PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "warp-lang", "numpy")
EXIT_USAGE = 2


def time_call(fn, *args, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


def bench_one(impl, case, num_envs, strikes):
    task = "lowlevel" if case == "lowlevel" else "global"
    env = StrikeEnv(EnvConfig(task=task, render_heightmap=case == "global", impl=impl))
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
    seconds = time_call(compiled, state, jax.random.PRNGKey(2))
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
        return jax.lax.scan(body, data, ctrls)[0].qpos

    def at_rest(params, data):
        model = env.model_for(params)
        body = lambda d, _: (mjx.step(model, d), None)
        return jax.lax.scan(body, data, None, length=substeps)[0].qpos

    raw_strike = jax.jit(vmap_with_axes(strike_motion, (0, data_axes, 0), 0))
    raw_rest = jax.jit(vmap_with_axes(at_rest, (0, data_axes), 0))
    start = time.perf_counter()
    raw_strike = raw_strike.lower(state.params, start_data, ctrls).compile()
    raw_compile_s = time.perf_counter() - start
    raw_rest = raw_rest.lower(state.params, state.data).compile()
    raw_per_s = num_envs * env.substeps_per_strike / time_call(raw_strike, state.params, start_data, ctrls)
    rest_per_s = num_envs * substeps / time_call(raw_rest, state.params, state.data)
    return {
        "impl": impl,
        "case": case,
        "task": task,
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
    }


def bench_arm(impl, num_envs):
    """Raw batched ``mjx.step`` of the whole arm (the plain-MuJoCo twin's model and solver
    settings) executing one of the global task's strikes in every environment: the arm placed at
    the strike's first joint set point, then stroke and settle on its servos; the moves between
    strokes are skipped, as in the tip model. Object sizes are the model file's (not randomised);
    poses come from the environment's resets."""
    tip_env = StrikeEnv(EnvConfig(task="global", render_heightmap=False, impl=impl))
    state = jax.jit(tip_env.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
    arm = model_lib.full_model(with_obstacles=True)
    arm.opt.iterations = max(arm.opt.iterations, ARM_SOLVER_ITERATIONS)
    arm.opt.ls_iterations = max(arm.opt.ls_iterations, ARM_SOLVER_ITERATIONS)
    index = model_lib.ModelIndex.of(arm)
    actuators = jnp.asarray([arm.actuator(name.removesuffix("_joint")).id for name in model_lib.ARM_JOINTS])
    target_size = jnp.asarray(2 * arm.geom_size[index.target_geom], jnp.float32)
    obstacle_heights = [
        2 * float(arm.geom_size[box][2]) for box in index.obstacle_box_geoms
    ]  # boxes and prisms of the file share their height
    arm_mx = mjx.put_model(arm, impl=impl)
    if impl == "warp":
        arm_mx = quiet_line_search(arm_mx)
        sizes = mjx.make_data(arm)
        data = mjx.make_data(
            arm,
            impl="warp",
            naconmax=num_envs * 2 * int(sizes._impl.contact.dist.shape[0]),
            njmax=2 * int(sizes._impl.efc_J.shape[0]),
        )
    else:
        data = mjx.make_data(arm)
    stroke = tip_env.stroke_substeps
    settle = tip_env.settle_substeps
    home_q = kinematics.tip_inverse_kinematics(jnp.asarray(model_lib.TIP_HOME))[0]

    def start(tip_qpos, action):
        target = planar_poses(tip_qpos[tip_env.index.target_qpos : tip_env.index.target_qpos + 7])
        plan = strike_lib.strike_plan(target, target_size, action, tip_env.config.strike, tip_env.timestep)
        qpos = jnp.asarray(arm.qpos0, jnp.float32)
        qpos = qpos.at[index.target_qpos : index.target_qpos + 7].set(free_joint_qpos(target, target_size[2]))
        for slot, (tip_adr, arm_adr) in enumerate(zip(tip_env.index.obstacle_qpos, index.obstacle_qpos)):
            free = tip_qpos[tip_adr : tip_adr + 7]
            placed = free_joint_qpos(planar_poses(free), obstacle_heights[slot])
            # A parked obstacle stays where the environment parked it.
            qpos = qpos.at[arm_adr : arm_adr + 7].set(jnp.where(free[2] > 1.0, free, placed))
        # A strike out of the arm's reach is not executed: the arm holds still at home.
        path = jnp.where(plan.reachable, plan.joint_path, home_q)
        qpos = qpos.at[jnp.asarray(index.drive_qpos)].set(path[0])
        ctrls = jnp.concatenate([path, jnp.broadcast_to(path[-1], (settle, 6))])
        ctrl = jnp.zeros(arm.nu, jnp.float32).at[actuators].set(path[0])
        return qpos, ctrl, ctrls, plan.reachable

    actions = jax.random.randint(jax.random.PRNGKey(3), (num_envs,), 0, tip_env.num_actions)
    qpos, ctrl, ctrls, reachable = jax.jit(jax.vmap(start))(state.data.qpos, actions)
    batch_axes = data_batch_axes(data)
    batched = jax.tree.map(
        lambda leaf, axis: leaf if axis is None else jnp.broadcast_to(leaf, (num_envs,) + leaf.shape), data, batch_axes
    )
    batched = batched.replace(qpos=qpos, ctrl=ctrl)

    def strike(data, ctrls):
        def substep(d, c):
            return mjx.step(arm_mx, d.replace(ctrl=d.ctrl.at[actuators].set(c))), None

        return jax.lax.scan(substep, data, ctrls)[0].qpos

    run = jax.jit(vmap_with_axes(strike, (batch_axes, 0), 0))
    target_xy = slice(index.target_qpos, index.target_qpos + 2)
    begin = time.perf_counter()
    run = run.lower(batched, ctrls).compile()
    compile_s = time.perf_counter() - begin
    seconds = time_call(run, batched, ctrls)
    # That the strikes push: how far the targets travelled (a strike's push is 5 cm).
    travel = jnp.linalg.norm(run(batched, ctrls)[:, target_xy] - qpos[:, target_xy], axis=-1)[reachable]
    substeps = stroke + settle
    strikes_per_s = num_envs / seconds
    return {
        "impl": impl,
        "case": "arm",
        "task": "global",
        "heightmap": False,
        "num_envs": num_envs,
        "strikes": 1,
        "substeps_per_strike": substeps,
        "solver_iterations": int(arm.opt.iterations),
        # Raw stepping is all this case times: it has no environment to compare with its raw step.
        "compile_s": compile_s,
        "raw_compile_s": None,
        "rollout_s": seconds,
        "strikes_per_s": strikes_per_s,
        "physics_steps_per_s": strikes_per_s * substeps,
        "raw_physics_steps_per_s": None,
        "ratio_to_raw": None,
        "raw_at_rest_physics_steps_per_s": None,
        "ratio_to_raw_at_rest": None,
        "ms_per_batched_physics_step": 1e3 * seconds / substeps,
        "executed_strikes": int(jnp.sum(reachable)),
        "median_target_travel_m": float(jnp.median(travel)),
    }


def package_versions() -> dict:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def format_table(results) -> str:
    lines = [
        f"{'impl':5s} {'case':13s} {'envs':>6s} {'compile s':>9s} {'strikes/s':>10s} {'phys/s':>11s} "
        f"{'raw/s':>11s} {'ratio':>5s} {'rest/s':>11s} {'ms/step':>7s} {'vs jax':>6s}"
    ]
    jax_rate = {(r["case"], r["num_envs"]): r["strikes_per_s"] for r in results if r["impl"] == "jax"}
    def shown(value, spec, width):
        return f"{'-':>{width}}" if value is None else f"{value:{width}{spec}}"

    for r in results:
        base = jax_rate.get((r["case"], r["num_envs"]))
        speedup = f"{r['strikes_per_s'] / base:5.1f}x" if base and r["impl"] != "jax" else "     -"
        lines.append(
            f"{r['impl']:5s} {r['case']:13s} {r['num_envs']:6d} {r['compile_s']:9.1f} {r['strikes_per_s']:10.0f} "
            f"{r['physics_steps_per_s']:11.0f} {shown(r['raw_physics_steps_per_s'], '.0f', 11)} "
            f"{shown(r['ratio_to_raw'], '.2f', 5)} {shown(r['raw_at_rest_physics_steps_per_s'], '.0f', 11)} "
            f"{r['ms_per_batched_physics_step']:7.2f} {speedup}"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--impl", nargs="+", default=["jax"], choices=IMPLS, help="MJX implementations to time")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192, 32768])
    parser.add_argument("--strikes", type=int, default=4, help="strikes per timed rollout")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument("--out", default=None, help="JSON file for the results, rewritten after every row")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_request:
        return exit_request.code
    try:
        if min(args.num_envs) < 1 or args.strikes < 1:
            raise ValueError("--num-envs and --strikes must be positive")
        for impl in args.impl:
            check_impl(impl)
        if args.out:
            check_writable(args.out)
    except (ValueError, OSError) as error:
        print(f"bench.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    device = jax.devices()[0]
    header = {
        "command": "python benchmarks/bench.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "device": device.device_kind,
        "platform": device.platform,
        "host": platform.processor() or platform.machine(),
        "versions": package_versions(),
    }
    results = []
    for impl in args.impl:
        for case in args.cases:
            for n in args.num_envs:
                row = bench_arm(impl, n) if case == "arm" else bench_one(impl, case, n, args.strikes)
                row["device"] = device.device_kind
                results.append(row)
                print(json.dumps(row), flush=True)
                if args.out:
                    with atomic_path(args.out) as tmp:
                        tmp.write_text(json.dumps({**header, "results": results}, indent=1) + "\n")
    print(f"\n{header['device']} ({header['platform']}); {header['command']}")
    print(format_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
