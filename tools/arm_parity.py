"""How far MJX is from the plain-MuJoCo twin when it steps the twin's own arm, not the tip model.

The parity test (``tests/test_parity.py``) compares a strike of the MJX environment (a light tip on
slide servos) with the same strike of the twin (the whole UR5 on its joint servos) and finds the
target's final positions 2.8 to 11.6 mm apart. This separates the two causes: for each of the same
cases it steps the twin's model (arm, solver settings and all) in MJX from the twin's state with
the twin's servo set points, substep for substep, and compares the target's final pose with the
twin's. What remains is the engines' difference alone, the gap that training on the whole arm in
MJX would leave.

    python tools/arm_parity.py                    # the parity test's 8 cases, MJX-JAX
    python tools/arm_parity.py --impl jax warp    # and MuJoCo Warp (on the GPU, or Warp's CPU backend)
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

from mjx_strike.core.poses import planar_poses  # noqa: E402
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv  # noqa: E402
from mjx_strike.evaluation import metrics  # noqa: E402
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
        cases.append((Scene(f"parity{index}", size, pose, (0.0, 0.0, 0.0), ()), int(rng.integers(16))))
    return cases


@jax.jit
def _replay(model, data, actuators, controls):
    """``data`` after one ``mjx.step`` per row of ``controls``, set on ``actuators`` before it."""

    def substep(d, ctrl):
        return mjx.step(model, d.replace(ctrl=d.ctrl.at[actuators].set(ctrl))), None

    return jax.lax.scan(substep, data, controls)[0]


def compare(scene: Scene, action: int, impl: str) -> dict:
    """One strike of ``scene`` in the twin and, from the same state, in MJX on the twin's model:
    the target's start and final poses (x, y, yaw) in both."""
    twin = MujocoStrikeEnv(scene)
    motion = twin.plan_motion(action)
    if motion.status != "executed":
        raise ValueError(f"{scene.name}: strike {action} is {motion.status} in the twin")
    controls = jnp.asarray(twin.servo_controls(motion), jnp.float32)
    model = mjx.put_model(twin.model, impl=impl)
    data = mjx.put_data(twin.model, twin.data, impl=impl)
    start = twin.object_poses()[0]
    started = time.perf_counter()
    final = _replay(model, data, jnp.asarray(twin.arm_actuator_ids), controls)
    a = twin.index.target_qpos
    mjx_pose = np.asarray(planar_poses(final.qpos[a : a + 7]), float)
    elapsed = time.perf_counter() - started
    return {"start": start, "twin": twin.step(action, motion).target_pose, "mjx": mjx_pose, "seconds": elapsed}


def gaps(result: dict) -> tuple[float, float]:
    """Position gap (m) and yaw gap (rad) between the twin's and MJX's final target poses."""
    position = float(np.linalg.norm(result["mjx"][:2] - result["twin"][:2]))
    return position, float(metrics.yaw_change(result["mjx"][2], result["twin"][2]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--impl", nargs="+", default=["jax"], choices=IMPLS, help="MJX implementations to compare")
    parser.add_argument("--cases", type=int, default=8, help="number of cases (default 8, as the parity test)")
    parser.add_argument("--seed", type=int, default=5, help="seed of the cases (default 5, the parity test's)")
    args = parser.parse_args(argv)
    try:
        if args.cases < 1:
            raise ValueError(f"--cases must be positive, got {args.cases}")
        for impl in args.impl:
            check_impl(impl)
    except ValueError as error:
        print(f"arm_parity.py: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    cases = parity_cases(args.seed, args.cases)
    for impl in args.impl:
        print(f"\nMJX {impl} on the twin's arm model ({jax.devices()[0].device_kind})")
        print("case     | strike |  gap mm | yaw gap rad | push twin mm | push MJX mm | s")
        position_gaps, yaw_gaps = [], []
        for scene, action in cases:
            result = compare(scene, action, impl)
            position, yaw = gaps(result)
            position_gaps.append(position)
            yaw_gaps.append(yaw)
            push_twin = np.linalg.norm(result["twin"][:2] - result["start"][:2])
            push_mjx = np.linalg.norm(result["mjx"][:2] - result["start"][:2])
            print(f"{scene.name:<8} | {action:>6} | {1e3 * position:7.3f} | {yaw:11.3f} | {1e3 * push_twin:12.1f} | "
                  f"{1e3 * push_mjx:11.1f} | {result['seconds']:.0f}", flush=True)
        print(f"median gap {1e3 * np.median(position_gaps):.3f} mm (largest {1e3 * max(position_gaps):.3f}), "
              f"median yaw gap {np.median(yaw_gaps):.3f} rad over {len(cases)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
