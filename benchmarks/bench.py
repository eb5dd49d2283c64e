"""Throughput of the push-by-strike environment against raw batched ``mjx.step``.

For each task and batch size: compile time of a jitted rollout, strikes/s and physics steps/s of a
random policy through ``mjx_strike.envs.rollout``, and raw ``mjx.step`` steps/s of the same models and
batch in the same run (driving the same strike motion, and with everything at rest), with the
ratios. Prints a table and writes JSON.

    python benchmarks/bench.py --num-envs 2048 8192 32768 --out bench.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

from mjx_strike import EnvConfig, StrikeEnv, random_policy, rollout
from mjx_strike.sim.mjx_backend import mjx

jax.config.update("jax_default_matmul_precision", "highest")


def time_call(fn, *args, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


def bench_one(task, render, num_envs, strikes):
    env = StrikeEnv(EnvConfig(task=task, render_heightmap=render))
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

    @jax.jit
    def strike_inputs(state, actions):
        data, commands, _, _ = jax.vmap(env.strike_commands)(state.params, state.data, actions)
        return data, commands

    start_data, commands = strike_inputs(state, actions)

    @jax.jit
    def raw_strike(params, data, commands):
        def one(params, data, commands):
            model = env.model_for(params)
            body = lambda d, c: (mjx.step(model, d.replace(ctrl=c)), None)
            return jax.lax.scan(body, data, commands)[0].qpos

        return jax.vmap(one)(params, data, commands)

    @jax.jit
    def raw_rest(params, data):
        def one(params, data):
            model = env.model_for(params)
            body = lambda d, _: (mjx.step(model, d), None)
            return jax.lax.scan(body, data, None, length=substeps)[0].qpos

        return jax.vmap(one)(params, data)

    raw_strike.lower(state.params, start_data, commands).compile()
    raw_rest.lower(state.params, state.data).compile()
    strike_s = time_call(raw_strike, state.params, start_data, commands)
    raw_per_s = num_envs * env.substeps_per_strike / strike_s
    rest_per_s = num_envs * substeps / time_call(raw_rest, state.params, state.data)
    return {
        "task": task,
        "heightmap": render,
        "num_envs": num_envs,
        "strikes": strikes,
        "substeps_per_strike": env.substeps_per_strike,
        "compile_s": compile_s,
        "rollout_s": seconds,
        "strikes_per_s": strikes_per_s,
        "physics_steps_per_s": physics_per_s,
        "raw_physics_steps_per_s": raw_per_s,
        "ratio_to_raw": physics_per_s / raw_per_s,
        "raw_at_rest_physics_steps_per_s": rest_per_s,
        "ratio_to_raw_at_rest": physics_per_s / rest_per_s,
        "ms_per_batched_physics_step": 1e3 * seconds / (strikes * env.substeps_per_strike),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192, 32768])
    parser.add_argument("--strikes", type=int, default=4, help="strikes per timed rollout")
    parser.add_argument(
        "--cases",
        nargs="+",
        default=["lowlevel", "global-nomap", "global"],
        choices=["lowlevel", "global-nomap", "global"],
    )
    parser.add_argument("--out", default=None, help="JSON file for the results")
    args = parser.parse_args(argv)
    if min(args.num_envs) < 1 or args.strikes < 1:
        parser.error("--num-envs and --strikes must be positive")
    results = []
    device = jax.devices()[0]
    for case in args.cases:
        task = "lowlevel" if case == "lowlevel" else "global"
        for n in args.num_envs:
            row = bench_one(task, case == "global", n, args.strikes)
            row["device"] = device.device_kind
            results.append(row)
            print(json.dumps(row), flush=True)
            if args.out:
                tmp = args.out + ".tmp"
                with open(tmp, "w") as f:
                    json.dump({"device": device.device_kind, "results": results}, f, indent=1)
                os.replace(tmp, args.out)
    print(
        f"\n{'case':14s} {'envs':>6s} {'compile s':>9s} {'strikes/s':>10s} {'phys/s':>10s} "
        f"{'raw/s':>10s} {'ratio':>6s} {'rest/s':>10s} {'ratio':>6s} {'ms/step':>7s}"
    )
    for r in results:
        case = r["task"] + ("" if r["task"] == "lowlevel" or r["heightmap"] else "-nomap")
        print(
            f"{case:14s} {r['num_envs']:6d} {r['compile_s']:9.1f} {r['strikes_per_s']:10.0f} "
            f"{r['physics_steps_per_s']:10.0f} {r['raw_physics_steps_per_s']:10.0f} {r['ratio_to_raw']:6.2f} "
            f"{r['raw_at_rest_physics_steps_per_s']:10.0f} {r['ratio_to_raw_at_rest']:6.2f} "
            f"{r['ms_per_batched_physics_step']:7.2f}"
        )


if __name__ == "__main__":
    sys.exit(main())
