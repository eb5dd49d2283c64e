"""How far MJX is from the plain-MuJoCo twin when it steps the twin's own arm, not the tip model.

The parity test (``tests/test_parity.py``) compares a strike of the MJX environment (a light tip on
slide servos) with the same strike of the twin (the whole UR5 on its joint servos) and finds the
target's final positions 2.8 to 11.6 mm apart. This separates the two causes: for each of the same
cases it steps the twin's model (arm, solver settings and all) in MJX from the twin's state with
the twin's servo set points, substep for substep, and compares the target's final pose with the
twin's. What remains is the engines' difference alone, the gap that training on the whole arm in
MJX would leave. With ``--random N`` the cases are N of the evaluation's generated scenes (two
obstacles each), struck ``--strikes`` times in a row straight at their first obstacle, each strike
compared from the twin's state: the obstacles' final positions are compared too.

    python tools/arm_parity.py                    # the parity test's 8 cases, MJX-JAX
    python tools/arm_parity.py --impl jax warp    # and MuJoCo Warp (on the GPU, or Warp's CPU backend)
    python tools/arm_parity.py --random 4 --strikes 4 --impl jax warp
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mjx_strike.core.strike import NUM_ACTIONS, nearest_action  # noqa: E402
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv  # noqa: E402
from mjx_strike.evaluation import metrics  # noqa: E402
from mjx_strike.evaluation.scene_sets import make_scenes  # noqa: E402
from mjx_strike.scene.schema import TARGET_SIZE_RANGES, Scene  # noqa: E402
from mjx_strike.sim.mjx_backend import IMPLS, check_impl, mjx  # noqa: E402

EXIT_USAGE = 2


def parity_cases(seed: int, count: int) -> list[tuple[Scene, int]]:
    """``count`` one-strike cases, (scene, action): a target of uniform size and pose near the
    table's centre, no obstacles, a uniform strike."""
    rng = np.random.default_rng(seed)
    cases = []
    for index in range(count):
        size = tuple(float(rng.uniform(*bounds)) for bounds in TARGET_SIZE_RANGES.values())
        pose = (
            float(rng.uniform(-0.12, 0.12)),
            float(rng.uniform(-0.12, 0.12)),
            float(rng.uniform(-np.pi, np.pi)),
        )
        cases.append((Scene(f"parity{index}", size, pose, (0.0, 0.0, 0.0), ()), int(rng.integers(NUM_ACTIONS))))
    return cases


@jax.jit
def _replay(model, data, actuators, controls):
    """``data`` after one ``mjx.step`` per row of ``controls``, set on ``actuators`` before it."""

    def substep(d, ctrl):
        return mjx.step(model, d.replace(ctrl=d.ctrl.at[actuators].set(ctrl))), None

    return jax.lax.scan(substep, data, controls)[0]


def strike_at_obstacle(twin: MujocoStrikeEnv, slot: int = 0) -> int:
    """The strike whose direction is closest to the line from the target to obstacle ``slot``."""
    target, obstacles = twin.object_poses()
    return nearest_action(float(np.arctan2(*(obstacles[slot, 1::-1] - target[1::-1]))))


def compare(twin: MujocoStrikeEnv, action: int, impl: str) -> dict | None:
    """Strike ``action`` from the twin's present state, in MJX on the twin's model and then in
    the twin (which it leaves struck): the target's start pose, the objects' final poses
    (x, y, yaw) in both and how far the twin moved each obstacle; None where the twin would not
    execute the strike."""
    motion = twin.plan_motion(action)
    if motion.status != "executed":
        return None
    controls = jnp.asarray(twin.servo_controls(motion), jnp.float32)
    model = mjx.put_model(twin.model, impl=impl)
    data = mjx.put_data(twin.model, twin.data, impl=impl)
    start_target, _ = twin.object_poses()
    started = time.perf_counter()
    final = _replay(model, data, jnp.asarray(twin.arm_actuator_ids), controls)
    mjx_target, mjx_obstacles = twin.object_poses(np.asarray(final.qpos, float))
    elapsed = time.perf_counter() - started
    outcome = twin.step(action, motion)
    return {
        "start": start_target,
        "twin": outcome.target_pose,
        "mjx": mjx_target,
        "twin_obstacles": outcome.obstacle_poses,
        "obstacles_moved": outcome.obstacle_displacement,
        "mjx_obstacles": mjx_obstacles,
        "seconds": elapsed,
    }


def gaps(result: dict) -> tuple[float, float, float]:
    """Between the twin's and MJX's final poses: the target's position gap (m) and yaw gap (rad),
    and the largest obstacle position gap (m; 0 without obstacles)."""
    position = float(np.linalg.norm(result["mjx"][:2] - result["twin"][:2]))
    yaw = float(metrics.yaw_change(result["mjx"][2], result["twin"][2]))
    obstacle = np.linalg.norm(result["mjx_obstacles"][:, :2] - result["twin_obstacles"][:, :2], axis=1)
    return position, yaw, float(obstacle.max(initial=0.0))


def compared_strikes(args, impl: str):
    """(case name, action, result) of every strike that the chosen cases execute."""
    if args.random is None:
        for scene, action in parity_cases(args.seed, args.cases):
            result = compare(MujocoStrikeEnv(scene), action, impl)
            if result is not None:
                yield scene.name, action, result
        return
    for scene in make_scenes(args.random, args.seed):
        twin = MujocoStrikeEnv(scene)
        for strike in range(args.strikes):
            action = strike_at_obstacle(twin)
            result = compare(twin, action, impl)
            if result is None:
                break
            yield f"{scene.name}.{strike}", action, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--impl", nargs="+", default=["jax"], choices=IMPLS, help="MJX implementations to compare")
    parser.add_argument("--cases", type=int, default=8, help="parity cases (default 8, as the parity test)")
    parser.add_argument("--random", type=int, default=None, metavar="N",
                        help="instead, N generated scenes with obstacles, struck at their first obstacle")
    parser.add_argument("--strikes", type=int, default=4, help="strikes in a row on each --random scene (default 4)")
    parser.add_argument("--seed", type=int, default=5, help="seed of the cases or scenes (default 5)")
    args = parser.parse_args(argv)
    try:
        for name in ("cases", "strikes", "random"):
            value = getattr(args, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name} must be positive, got {value}")
        for impl in args.impl:
            check_impl(impl)
    except ValueError as error:
        print(f"arm_parity.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    for impl in args.impl:
        print(f"\nMJX {impl} on the twin's arm model ({jax.devices()[0].device_kind})")
        print("case     | strike |  gap mm | yaw gap rad | push twin mm | push MJX mm | obstacle gap mm | "
              "obstacles moved (twin) mm | s")
        target_gaps, yaw_gaps, obstacle_gaps = [], [], []
        for name, action, result in compared_strikes(args, impl):
            position, yaw, obstacle = gaps(result)
            target_gaps.append(position)
            yaw_gaps.append(yaw)
            obstacle_gaps.append(obstacle)
            push_twin = np.linalg.norm(result["twin"][:2] - result["start"][:2])
            push_mjx = np.linalg.norm(result["mjx"][:2] - result["start"][:2])
            moved = result["obstacles_moved"].sum()
            print(f"{name:<8} | {action:>6} | {1e3 * position:7.3f} | {yaw:11.3f} | {1e3 * push_twin:12.1f} | "
                  f"{1e3 * push_mjx:11.1f} | {1e3 * obstacle:15.3f} | {1e3 * moved:25.1f} | {result['seconds']:.0f}",
                  flush=True)
        if not target_gaps:
            print("no strike was executed")
            continue
        print(f"target: median gap {1e3 * np.median(target_gaps):.3f} mm (largest {1e3 * max(target_gaps):.3f}), "
              f"median yaw gap {np.median(yaw_gaps):.3f} rad; obstacles: largest gap "
              f"{1e3 * max(obstacle_gaps):.3f} mm; over {len(target_gaps)} strikes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
