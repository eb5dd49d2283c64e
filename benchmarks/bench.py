"""Throughput of the push-by-strike environment against raw batched ``mjx.step``.

For each task and batch size: compile time of a jitted rollout, strikes/s and physics steps/s of a
random policy through ``mjx_strike.rollout``, raw ``mjx.step`` steps/s of the same model and batch
in the same run, and their ratio. Prints a table and writes JSON.

    python benchmarks/bench.py --num-envs 2048 8192 32768 --out bench.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjx_strike import EnvConfig, StrikeEnv, random_policy, rollout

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

    # Raw physics: the same model and batch, nothing but mjx.step in a scan.
    substeps = strikes * env.substeps_per_strike
    model, data = env.mjx_model, state.data

    @jax.jit
    def raw(data):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(model, d), None

        return jax.lax.scan(body, data, None, length=substeps)[0].qpos

    raw.lower(data).compile()
    raw_s = time_call(raw, data)
    raw_per_s = num_envs * substeps / raw_s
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
    print(f"\n{'case':14s} {'envs':>6s} {'compile s':>9s} {'strikes/s':>10s} {'phys/s':>10s} {'raw/s':>10s} {'ratio':>6s} {'ms/step':>7s}")
    for r in results:
        case = r["task"] + ("" if r["task"] == "lowlevel" or r["heightmap"] else "-nomap")
        print(
            f"{case:14s} {r['num_envs']:6d} {r['compile_s']:9.1f} {r['strikes_per_s']:10.0f} "
            f"{r['physics_steps_per_s']:10.0f} {r['raw_physics_steps_per_s']:10.0f} {r['ratio_to_raw']:6.2f} "
            f"{r['ms_per_batched_physics_step']:7.2f}"
        )


if __name__ == "__main__":
    sys.exit(main())
