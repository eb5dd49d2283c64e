"""The plain-MuJoCo twin of the strike environment: the whole UR5 arm, one scene, one strike a step.

The MJX environment (``strike_env``) drives a lone striking sphere along the arm's tip path; this twin
compiles ``model.full_model`` for one :class:`~mjx_strike.scene.schema.Scene` with its exact sizes and
drives the six arm joints on their position servos. Both decode a strike with the same code
(``strike.decode_strike``, ``kinematics``), and they share the observation (``envs.observation``)
and the reward, success and out-of-bounds rules (``core.rules``), so a policy trained in MJX runs
here unchanged and the parity test measures what the simulated arm changes.

One strike, as the arm executes it: from where the tip is, up to the safe height, across, and down
to the pre-strike point (``strike.transfer_path``); a dwell there; the stroke of ``decode_strike``;
the settle time of MJX with the tip held at the stroke's end; straight up to the safe height.
Every tip waypoint goes through ``kinematics.tip_inverse_kinematics``, and the servos track the
joint path with a velocity lead.
The set points of the moves between strokes are smoothed so that the arm is at rest when the stroke
begins, as the MJX tip is. A strike is not executed, and says why, when a waypoint is outside the
arm's workspace ("unreachable") or when the tip would come down on an obstacle ("blocked"; MJX
would place its tip inside that obstacle).

Cylindrical obstacles are MuJoCo's cylinder geoms (``cylinders="primitive"``, plain MuJoCo collides
them with boxes as MuJoCo Warp does), or the 16-sided prisms MJX-JAX simulates (``"prism"``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_strike.core import kinematics
from mjx_strike.core import strike as strike_lib
from mjx_strike.core.poses import free_joint_qpos, yaw_of_quaternion
from mjx_strike.core.rules import strike_outcome
from mjx_strike.core.shapes import KIND_OF_SHAPE, ShapeKind
from mjx_strike.envs import observation
from mjx_strike.envs.config import CYLINDER_GEOMS, EnvConfig
from mjx_strike.scene.schema import ObjectDefaults, Scene, SceneError
from mjx_strike.sim import model as model_lib


def scene_to_params(scene: Scene, defaults: ObjectDefaults = ObjectDefaults()):
    """``(ObjectParams, target pose [3], obstacle poses [M, 3])`` of a scene, as NumPy arrays.

    M is 0 for a scene without obstacles (the model is then compiled without obstacle bodies) and
    ``model.NUM_OBSTACLE_SLOTS`` otherwise; slots the scene does not fill are marked absent.
    Kinds and sizes follow ``core.shapes`` (a cylinder's [radius, height] becomes
    [radius, radius, height]).
    """
    count = len(scene.obstacles)
    if count > model_lib.NUM_OBSTACLE_SLOTS:
        raise SceneError(
            f"scene {scene.name!r}: obstacles: {count} obstacles, but the model has "
            f"{model_lib.NUM_OBSTACLE_SLOTS} obstacle slots"
        )
    slots = model_lib.NUM_OBSTACLE_SLOTS if count else 0
    kind = np.full(slots, ShapeKind.BOX, np.int32)
    size = np.tile(np.array([0.05, 0.05, 0.04]), (slots, 1))
    mass = np.full(slots, defaults.obstacle_mass)
    present = np.zeros(slots, bool)
    poses = np.zeros((slots, 3))
    for i, obstacle in enumerate(scene.obstacles):
        kind[i] = KIND_OF_SHAPE[obstacle.shape]
        if kind[i] == ShapeKind.CYLINDER:
            size[i] = (obstacle.size[0], obstacle.size[0], obstacle.size[1])
        else:
            size[i] = obstacle.size
        if obstacle.mass is not None:
            mass[i] = obstacle.mass
        present[i] = True
        poses[i] = obstacle.pose
    params = model_lib.ObjectParams(
        target_size=np.asarray(scene.target_size, float),
        target_mass=np.asarray(defaults.target_mass if scene.target_mass is None else scene.target_mass),
        obstacle_kind=kind,
        obstacle_size=size,
        obstacle_mass=mass,
        obstacle_present=present,
        friction=np.asarray(defaults.friction if scene.friction is None else scene.friction),
    )
    return params, np.asarray(scene.target_pose, float), poses


@dataclasses.dataclass(frozen=True)
class StrikeOutcome:
    """What one strike did. ``status`` is that of its :class:`ArmMotion`; a strike that was not
    executed left everything where it was. Poses are [x, y, yaw]; ``target_path`` [T, 2] is the
    target's centre at every physics substep (the start included); ``obstacle_displacement`` [K]
    is how far each obstacle's centre moved, the collision penalty's measure."""

    action: int
    status: str
    blocking_obstacle: int | None
    reward: float
    success: bool
    out_of_bounds: bool
    goal_distance: float
    target_pose: np.ndarray
    obstacle_poses: np.ndarray
    target_path: np.ndarray
    obstacle_displacement: np.ndarray
    substeps: int
    collided: bool = False  # an episode-ending collision under ``EnvConfig.end_on_collision``

    @property
    def executed(self) -> bool:
        return self.status == "executed"

    @property
    def done(self) -> bool:
        return self.success or self.out_of_bounds or self.collided


@dataclasses.dataclass(frozen=True)
class ArmMotion:
    """One strike as the arm would execute it.

    ``status`` is "executed" (the motion is valid), "unreachable" (a tip waypoint lies outside the
    arm's workspace) or "blocked" (the tip would come down on obstacle ``blocking_obstacle`` at
    the pre-strike point). ``joint_path`` [T, 6] holds the joint set points, one per substep, of
    the approach and dwell (the first ``stroke_start`` rows), the stroke, the settle (the tip held
    at the stroke's end) and the withdrawal; ``end_tip`` is where the tip waits afterwards.
    """

    status: str
    strike: strike_lib.DecodedStrike
    joint_path: np.ndarray | None = None
    end_tip: np.ndarray | None = None
    stroke_start: int = 0
    blocking_obstacle: int | None = None


def _decode_strike(target_pose, target_size, action, config, timestep):
    decoded = strike_lib.decode_strike(target_pose, target_size, action, config, timestep)
    return decoded, strike_lib.pre_strike_position(decoded, config, timestep)


# Compiled once per process: the strike decoder and the inverse kinematics run eagerly far too
# slowly (hundreds of milliseconds a call) for an evaluation loop.
_decode_strike_jit = jax.jit(_decode_strike, static_argnums=(3, 4))
_tip_ik_jit = jax.jit(kinematics.tip_inverse_kinematics)
_observe_jit = jax.jit(observation.observe, static_argnums=(0, 1))
_tip_start_blocked_jit = jax.jit(strike_lib.tip_start_blocked, static_argnums=(5,))


IK_CHUNK = 256
# Seconds the arm holds at the pre-strike point, the smoothing's settling of the set point
# included. Too short for the arm to stop entirely (it still turns a little when the stroke
# starts, which moves the target against an arm at rest); the shipped policies' figures are
# measured with it (docs/experiments.md).
DWELL_TIME = 0.15


def _hold(path, count):
    return np.repeat(path[-1:], count, 0)


def _unwrap_from(previous, path):
    return np.unwrap(np.concatenate([previous[None], path]), axis=0)[1:]


def tip_ik(points) -> tuple[np.ndarray, bool]:
    """Joint angles [P, 6] for tip points [P, 3] and whether all are reachable.

    Points go through in chunks of ``IK_CHUNK`` (the last one padded) so that one shape is ever
    compiled.
    """
    points = np.asarray(points, np.float32).reshape(-1, 3)
    count = len(points)
    padded = IK_CHUNK * max(1, math.ceil(count / IK_CHUNK))
    batch = np.concatenate([points, np.repeat(points[-1:], padded - count, 0)])
    joints, reachable = [], []
    for chunk in batch.reshape(-1, IK_CHUNK, 3):
        q, ok = _tip_ik_jit(chunk)
        joints.append(np.asarray(q, float))
        reachable.append(np.asarray(ok))
    return np.concatenate(joints)[:count], bool(np.all(np.concatenate(reachable)[:count]))


class MujocoStrikeEnv:
    """One scene in plain MuJoCo with the full UR5 (see the module docstring).

    ``config`` is the MJX environment's :class:`EnvConfig`: its task sets the observation
    ("lowlevel": the 6-d pose and goal; "global": a dict with the height map too) and whether the
    collision penalty enters the reward; its strike settings and goal threshold are used as they
    are. ``transfer_speed`` (m/s) paces the arm's moves between strikes, ``smoothing_time`` (s) is
    the window of the set-point smoothing, ``dwell_time`` (s) how long the arm holds still at the
    pre-strike point before the stroke (at least two smoothing windows). ``frame_hook``, when
    given, is called with ``(model, data)`` every ``frame_every`` substeps (for videos).
    """

    def __init__(
        self,
        scene: Scene,
        config: EnvConfig = EnvConfig(),
        defaults: ObjectDefaults = ObjectDefaults(),
        transfer_speed: float = 1.0,
        dwell_time: float = DWELL_TIME,
        smoothing_time: float = 0.04,
        solver_iterations: int = model_lib.ARM_SOLVER_ITERATIONS,
        frame_hook: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
        frame_every: int = 4,
        cylinders: str = "primitive",
    ):
        config.validate()
        if cylinders not in CYLINDER_GEOMS:
            raise ValueError(f"cylinders must be one of {CYLINDER_GEOMS}, got {cylinders!r}")
        if not transfer_speed > 0:
            raise ValueError(f"transfer_speed must be positive, got {transfer_speed}")
        if dwell_time < 0:
            raise ValueError(f"dwell_time must be >= 0, got {dwell_time}")
        self.scene = scene
        self.config = config
        self.params, self._start_target, self._start_obstacles = scene_to_params(scene, defaults)
        self.model = model_lib.full_model(
            with_obstacles=bool(scene.obstacles), params=self.params, solver_iterations=solver_iterations,
            primitive_cylinders=cylinders == "primitive",
        )
        self.index = model_lib.ModelIndex.of(self.model)
        self._switch_off_parked_geoms()
        self.data = mujoco.MjData(self.model)
        self.timestep = float(self.model.opt.timestep)
        self.max_step = transfer_speed * self.timestep  # transfer waypoints: one per substep
        self.smoothing_substeps = max(1, math.ceil(smoothing_time / self.timestep))
        # Two moving averages reach the held end point 2 (window - 1) substeps after it.
        self.dwell_substeps = max(math.ceil(dwell_time / self.timestep), 2 * self.smoothing_substeps)
        self.settle_substeps = config.strike.settle_substeps(self.timestep)
        self.frame_hook, self.frame_every = frame_hook, frame_every
        self._drive_qpos = np.asarray(self.index.drive_qpos)
        servos = model_lib.ArmServos.of(self.model)
        # The actuators of the six arm joints, in model_lib.ARM_JOINTS order.
        self.arm_actuator_ids = servos.actuator_ids
        self._velocity_lead = servos.velocity_lead
        present = np.asarray(self.params.obstacle_present)
        self._object_qpos = [self.index.target_qpos] + [
            adr for adr, p in zip(self.index.obstacle_qpos, present) if p
        ]
        self.reset()

    def _switch_off_parked_geoms(self) -> None:
        """The geom a present obstacle does not use is parked above its body, where it never
        touches anything it should, so it stops colliding. (An absent slot keeps
        its geoms: they hold it at rest on the floor, off the table.)"""
        idx = self.index
        for slot, (box, cylinder) in enumerate(zip(idx.obstacle_box_geoms, idx.obstacle_cylinder_geoms)):
            if self.params.obstacle_present[slot]:
                unused = cylinder if self.params.obstacle_kind[slot] == ShapeKind.BOX else box
                self.model.geom_contype[unused] = 0
                self.model.geom_conaffinity[unused] = 0

    # --------------------------------------------------------------------------- state
    def reset(self) -> np.ndarray | dict:
        """Objects back at the scene's poses, the arm still with its tip at ``model.TIP_HOME``."""
        mujoco.mj_resetData(self.model, self.data)
        idx = self.index
        qpos = self.data.qpos
        height = self.params.target_size[2]
        qpos[idx.target_qpos : idx.target_qpos + 7] = self._free_qpos(self._start_target, height)
        for i, adr in enumerate(idx.obstacle_qpos):
            qpos[adr : adr + 7] = self._obstacle_qpos(i)
        home_q, reachable = tip_ik(np.asarray(model_lib.TIP_HOME)[None])
        if not reachable:
            raise RuntimeError(f"the arm cannot reach its home tip position {model_lib.TIP_HOME}")
        self._q_command = home_q[0]
        qpos[self._drive_qpos] = self._q_command
        self.data.ctrl[self.arm_actuator_ids] = self._q_command
        mujoco.mj_forward(self.model, self.data)
        self._tip_command = np.asarray(model_lib.TIP_HOME, float)
        self._obstacles_start = self.object_poses()[1]
        self.goal = np.asarray(self.scene.goal, float)
        self.strikes = 0
        self._substep_count = 0
        return self.observe()

    @staticmethod
    def _free_qpos(pose, height) -> np.ndarray:
        return np.asarray(free_joint_qpos(np.asarray(pose, np.float32), np.float32(height)), float)

    def _obstacle_qpos(self, slot: int) -> np.ndarray:
        height = self.params.obstacle_size[slot, 2]
        if self.params.obstacle_present[slot]:
            return self._free_qpos(self._start_obstacles[slot], height)
        # An absent slot's geoms sit park_height(slot) above its body: lowering the body by as much
        # rests them on the floor plane, still, far off the table.
        park = np.array([1.0 + slot, 1.0, height / 2 - model_lib.park_height(slot)])
        return np.concatenate([park, [1.0, 0.0, 0.0, 0.0]])

    def set_goal(self, goal) -> None:
        """Strike towards another goal (x, y, yaw), e.g. the next waypoint of a plan."""
        self.goal = np.asarray(goal, float).reshape(3)

    def object_poses(self, qpos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Target pose [3] and the present obstacles' poses [K, 3], now or in ``qpos`` (of this
        model, e.g. from MJX)."""
        qpos = self.data.qpos if qpos is None else np.asarray(qpos)
        free = np.array([qpos[adr : adr + 7] for adr in self._object_qpos])
        poses = np.concatenate([free[:, :2], np.asarray(yaw_of_quaternion(free[:, 3:7]))[:, None]], 1)
        return poses[0], poses[1:]

    def tip_position(self) -> np.ndarray:
        return self.data.site_xpos[self.index.tip_site].copy()

    def observe(self) -> np.ndarray | dict:
        """The observation the MJX environment gives for the same poses (``envs.observation``),
        as float32 NumPy arrays; only the present obstacles are seen."""
        target, obstacles = self.object_poses()
        present = np.asarray(self.params.obstacle_present)
        obs = _observe_jit(
            self.config.task,
            self.config.render_heightmap,
            target,
            obstacles,
            self.goal,
            np.asarray(self.params.target_size, np.float32),
            np.asarray(self.params.obstacle_kind)[present],
            np.asarray(self.params.obstacle_size, np.float32)[present],
        )
        return jax.tree.map(np.asarray, obs)

    # --------------------------------------------------------------------------- strike
    def _smooth(self, held, path):
        """Twice a moving average of ``smoothing_substeps`` over the set points, ``held`` before:
        the servos then see bounded accelerations instead of velocity steps, which would leave
        the arm ringing when the stroke starts. The result ends on ``path``'s last row only if
        ``path`` ends with at least 2 (window - 1) equal rows."""
        window = self.smoothing_substeps
        if window <= 1:
            return path
        padded = np.concatenate([np.repeat(held[None], 2 * window, 0), path])
        kernel = np.ones(window) / window
        for _ in range(2):
            padded = np.apply_along_axis(lambda c: np.convolve(c, kernel, "full")[: len(c)], 0, padded)
        return padded[2 * window :]

    def _blocking_obstacle(self, tip) -> int | None:
        """Index of a present obstacle the tip would come down on at ``tip`` [3], or None."""
        _, poses = self.object_poses()
        present = np.asarray(self.params.obstacle_present)
        kinds = np.asarray(self.params.obstacle_kind)[present]
        blocked = _tip_start_blocked_jit(
            jnp.asarray(tip, jnp.float32),
            jnp.asarray(kinds),
            jnp.asarray(poses, jnp.float32),
            jnp.asarray(np.asarray(self.params.obstacle_size)[present], jnp.float32),
            jnp.ones(len(poses), bool),
            self.config.strike,
        )
        hits = np.flatnonzero(np.asarray(blocked))
        return int(hits[0]) if hits.size else None

    def arm_motion(self, action: int) -> ArmMotion:
        """The arm's joint set points for one strike, one row per substep (see :class:`ArmMotion`)."""
        cfg = self.config.strike
        target, _ = self.object_poses()
        decoded, pre_strike = _decode_strike_jit(
            jnp.asarray(target, jnp.float32),
            jnp.asarray(self.params.target_size, jnp.float32),
            jnp.asarray(action, jnp.int32),
            cfg,
            self.timestep,
        )
        decoded = jax.tree.map(np.asarray, decoded)
        if not decoded.reachable:
            return ArmMotion("unreachable", decoded)
        pre_strike = np.asarray(pre_strike, float)
        blocking = self._blocking_obstacle(pre_strike)
        if blocking is not None:
            return ArmMotion("blocked", decoded, blocking_obstacle=blocking)
        approach = strike_lib.transfer_path(self._tip_command, pre_strike, cfg, self.max_step)
        stroke_end = decoded.tip_path[-1].astype(float)
        raised = np.array([stroke_end[0], stroke_end[1], cfg.safe_height])
        withdrawal = strike_lib.transfer_path(stroke_end, raised, cfg, self.max_step)
        q_moves, reachable = tip_ik(np.concatenate([approach, withdrawal]))
        if not reachable:
            return ArmMotion("unreachable", decoded)
        q_approach, q_withdrawal = q_moves[: len(approach)], q_moves[len(approach) :]
        # The closed-form IK wraps angles to [-pi, pi); the servos need a continuous path.
        q_approach = _unwrap_from(self._q_command, q_approach)
        stroke = _unwrap_from(q_approach[-1], decoded.joint_path.astype(float))
        q_withdrawal = _unwrap_from(stroke[-1], q_withdrawal)
        lead_in = self._smooth(
            self._q_command, np.concatenate([q_approach, _hold(q_approach, self.dwell_substeps)])
        )
        # As in MJX the tip holds still at the end of the stroke while the objects settle.
        settle = _hold(stroke, self.settle_substeps)
        lead_out = self._smooth(
            stroke[-1], np.concatenate([q_withdrawal, _hold(q_withdrawal, 2 * self.smoothing_substeps)])
        )
        return ArmMotion(
            "executed",
            decoded,
            joint_path=np.concatenate([lead_in, stroke, settle, lead_out]),
            end_tip=withdrawal[-1],
            stroke_start=len(lead_in),
        )

    def servo_controls(self, motion: ArmMotion) -> np.ndarray:
        """The arm servos' set points [T, 6] that :meth:`step` applies, one row per substep, for
        an executed ``motion`` planned from the current state: its joint path led by the servos'
        lag."""
        velocity = np.diff(np.concatenate([self._q_command[None], motion.joint_path]), axis=0) / self.timestep
        return motion.joint_path + self._velocity_lead * velocity

    def step(self, action: int, motion: ArmMotion | None = None) -> StrikeOutcome:
        """Execute strike ``action`` (0..15) and return what it did. ``motion``: what
        ``arm_motion(action)`` returned since the last strike, for a caller that has it already."""
        action = int(action)
        if not 0 <= action < strike_lib.NUM_ACTIONS:
            raise ValueError(f"action must be in [0, {strike_lib.NUM_ACTIONS}), got {action}")
        idx = self.index
        before_target, before_obstacles = self.object_poses()
        if motion is None:
            motion = self.arm_motion(action)
        target_path = [before_target[:2].copy()]
        if motion.status == "executed":
            path = motion.joint_path
            qpos = self.data.qpos
            for ctrl in self.servo_controls(motion):
                self.data.ctrl[self.arm_actuator_ids] = ctrl
                mujoco.mj_step(self.model, self.data)
                self._substep_count += 1
                target_path.append(qpos[idx.target_qpos : idx.target_qpos + 2].copy())
                if self.frame_hook is not None and self._substep_count % self.frame_every == 0:
                    self.frame_hook(self.model, self.data)
            self._q_command = path[-1]
            self._tip_command = motion.end_tip
        self.strikes += 1
        return self._outcome(action, motion, before_target, before_obstacles, np.array(target_path))

    def _outcome(self, action, motion, before_target, before_obstacles, target_path) -> StrikeOutcome:
        """Reward, success and out-of-bounds through ``rules.strike_outcome``, as in MJX."""
        target, obstacles = self.object_poses()
        displacement = np.linalg.norm(obstacles[:, :2] - before_obstacles[:, :2], axis=1)
        result = strike_outcome(
            self.config, before_target, target, self.data.qpos[self.index.target_qpos + 2],
            before_obstacles, obstacles, self.goal, self._obstacles_start,
        )
        reward, distance = float(result.reward), float(result.goal_distance)
        success, out_of_bounds = bool(result.success), bool(result.out_of_bounds)
        return StrikeOutcome(
            collided=bool(result.collided),
            action=action,
            status=motion.status,
            blocking_obstacle=motion.blocking_obstacle,
            reward=reward,
            success=success,
            out_of_bounds=out_of_bounds,
            goal_distance=distance,
            target_pose=target,
            obstacle_poses=obstacles,
            target_path=target_path,
            obstacle_displacement=displacement,
            substeps=len(target_path) - 1,
        )
