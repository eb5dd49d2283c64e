"""The MJX push-by-strike environment: one environment, pure functions over pytrees.

As in MuJoCo Playground, :class:`SingleStrikeEnv` acts on a single environment: ``reset(key)`` gives a
:class:`State`, ``step(state, action)`` the state one strike later; both are jit/vmap-clean.
Batching and the reset of finished environments are wrappers (``envs.wrappers``);
:class:`StrikeEnv` is the task under both, the batched environment that training and
``rollout`` use. One strike is one step; its physics substeps (stroke, then settle) run in a
``lax.scan`` of fixed length, so a batch stays in lock-step.

What strikes is ``EnvConfig.robot`` (``envs.drives``): the reduced model's tip or the whole arm.
Either is placed at the pre-strike point before the stroke and back home after it without
simulating those moves: in the arm they pass above every object (see ``strike.transfer_path``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_strike.core import layouts
from mjx_strike.core import strike as strike_lib
from mjx_strike.core.poses import free_joint_qpos, planar_poses
from mjx_strike.core.rules import strike_outcome
from mjx_strike.core.shapes import SHAPE_NAMES, TABLE_HALF_EXTENT, ShapeKind, bounding_radius
from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.envs import observation
from mjx_strike.envs.config import EnvConfig
from mjx_strike.envs.drives import make_drive
from mjx_strike.envs.wrappers import AutoReset, Batched
from mjx_strike.scene.schema import OBSTACLE_SIZE_RANGES, TARGET_SIZE_RANGES, Obstacle, Scene
from mjx_strike.sim import model as model_lib
from mjx_strike.sim.mjx_backend import check_impl, data_batch_axes, mjx, put_model

# Candidate layouts drawn per reset; where none is valid the first is taken unchecked. Bounding
# circles of three objects on the 0.5 m table leave few valid places when the sizes drawn are
# large, so that fewer candidates leave some layouts overlapping.
LAYOUT_TRIES = 512
# Candidate blocked layouts drawn per reset where EnvConfig.blocked_fraction > 0.
BLOCKED_TRIES = 512


@struct.dataclass
class State:
    """One environment's state (a pytree; batched states carry a leading [N] axis).

    ``obs`` is the observation to act on (after an auto-reset); ``final_obs`` the true observation
    reached by the last strike, before any reset; ``terminal`` marks goal reached, out of bounds
    or (under ``end_on_collision``) an obstacle disturbed, ``truncated`` the strike limit;
    ``valid`` is False where physics diverged (non-finite, or
    finite far beyond any real motion) and the environment was reset (learners must drop that
    transition).
    """

    data: mjx.Data
    params: model_lib.ObjectParams
    goal: jax.Array  # [3]
    obs: Any
    final_obs: Any
    reward: jax.Array
    done: jax.Array
    terminal: jax.Array
    truncated: jax.Array
    valid: jax.Array
    metrics: dict
    info: dict


class SingleStrikeEnv:
    """One push-by-strike environment on MJX; see the module docstring."""

    # The entries of ``info`` that belong to the episode under way, renewed by an auto-reset.
    episode_info = ("strikes", "episode_return", "obstacles_start")

    def __init__(self, config: EnvConfig = EnvConfig()):
        config.validate()
        check_impl(config.impl)
        self.config = config
        self.with_obstacles = config.task == GLOBAL
        warp = config.impl == "warp"
        self.drive = make_drive(config.robot, self.with_obstacles, primitive_cylinders=warp)
        self.mj_model = self.drive.mj_model
        self.mj_model.opt.integrator = model_lib.INTEGRATORS[config.integrator]
        self.index = model_lib.ModelIndex.of(self.mj_model)
        self.mjx_model = put_model(self.mj_model, config.impl, config.warp_graph_mode)
        self.nominal_meshes = None if warp else model_lib.nominal_cylinder_meshes(self.mjx_model, self.index)
        if warp:
            # MJX-Warp allocates contacts and constraint rows up front: twice what MJX-JAX's static
            # collision pairs can produce at most (a true cylinder may touch a box at more points
            # than the prism does).
            jax_data = mjx.make_data(self.drive.build(primitive_cylinders=False))
            self.contacts_per_env = 2 * int(jax_data._impl.contact.dist.shape[0])
            self.constraints_per_env = 2 * int(jax_data._impl.efc_J.shape[0])
        self.timestep = float(self.mj_model.opt.timestep)
        self.stroke_substeps = config.strike.stroke_substeps(self.timestep)
        self.settle_substeps = config.strike.settle_substeps(self.timestep)
        self.substeps_per_strike = self.stroke_substeps + self.settle_substeps
        # Physics substeps a placement runs (see _settle); none where the drive does not rest.
        self.placement_substeps = self.settle_substeps if self.drive.rests_at_placement else 0
        self.num_obstacles = self.index.num_obstacles
        self.num_actions = strike_lib.NUM_ACTIONS

    # ------------------------------------------------------------------------------ sampling
    def sample_params(self, key) -> model_lib.ObjectParams:
        cfg = self.config
        keys = jax.random.split(key, 8)
        length_range = TARGET_SIZE_RANGES["length"]
        height_range = TARGET_SIZE_RANGES["height"]
        target_size = jnp.stack(
            [
                jax.random.uniform(keys[0], (), minval=length_range[0], maxval=length_range[1]),
                jax.random.uniform(keys[1], (), minval=length_range[0], maxval=length_range[1]),
                jax.random.uniform(keys[2], (), minval=height_range[0], maxval=height_range[1]),
            ]
        )
        m = self.num_obstacles
        shape = jax.random.randint(keys[3], (m,), 0, len(SHAPE_NAMES))
        box = OBSTACLE_SIZE_RANGES["cuboid"]
        cyl = OBSTACLE_SIZE_RANGES["cylinder"]
        u = jax.random.uniform(keys[4], (m, 3))
        box_ranges = jnp.asarray(list(box.values()))
        box_size = box_ranges[:, 0] + u * (box_ranges[:, 1] - box_ranges[:, 0])
        is_cube = shape == SHAPE_NAMES.index("cube")
        box_size = jnp.where(is_cube[:, None], box_size.at[:, 1].set(box_size[:, 0]), box_size)
        radius = cyl["radius"][0] + u[:, 0] * (cyl["radius"][1] - cyl["radius"][0])
        cyl_height = cyl["height"][0] + u[:, 2] * (cyl["height"][1] - cyl["height"][0])
        cyl_size = jnp.stack([radius, radius, cyl_height], -1)
        is_cylinder = shape == SHAPE_NAMES.index("cylinder")
        uniform = lambda k, r, n=(): jax.random.uniform(k, n, minval=r[0], maxval=r[1])
        return model_lib.ObjectParams(
            target_size=target_size,
            target_mass=uniform(keys[5], cfg.target_mass_range),
            # int32, not the weak type of two Python ints: a restored checkpoint holds int32, and a
            # weak-typed field here would make every jitted function compile again for it.
            obstacle_kind=jnp.where(is_cylinder, ShapeKind.CYLINDER, ShapeKind.BOX).astype(jnp.int32),
            obstacle_size=jnp.where(is_cylinder[:, None], cyl_size, box_size),
            obstacle_mass=uniform(keys[6], cfg.obstacle_mass_range, (m,)),
            obstacle_present=jnp.ones((m,), bool),
            friction=uniform(keys[7], cfg.friction_range),
        )

    def sample_layout(self, key, params):
        """Target pose [3], obstacle poses [M, 3] and goal [3], with no two footprints overlapping.

        Uses bounding circles (conservative) and draws LAYOUT_TRIES candidates, keeping the first
        valid one, so that sampling has a fixed cost inside jit.
        """
        cfg = self.config
        target_r = bounding_radius(ShapeKind.BOX, params.target_size)
        obstacle_r = bounding_radius(params.obstacle_kind, params.obstacle_size)
        tries = LAYOUT_TRIES
        keys = jax.random.split(key, 6)
        limit = TABLE_HALF_EXTENT
        target_lim = limit - cfg.start_margin - target_r
        target_xy = jax.random.uniform(keys[0], (tries, 2), minval=-target_lim, maxval=target_lim)
        yaws = jax.random.uniform(keys[1], (tries, 2 + self.num_obstacles), minval=-jnp.pi, maxval=jnp.pi)
        if cfg.task == LOWLEVEL:
            offset = jax.random.uniform(
                keys[2], (tries, 2), minval=-cfg.lowlevel_goal_range, maxval=cfg.lowlevel_goal_range
            )
            goal_lim = limit - target_r
            goal_xy = target_xy + offset
            goal_ok = jnp.all(jnp.abs(goal_xy) <= goal_lim, -1)
            # Goals already reached at the start teach nothing.
            goal_ok &= jnp.linalg.norm(offset, axis=-1) > cfg.goal_threshold
            choice = jnp.argmax(goal_ok)
            goal_xy = jnp.where(goal_ok.any(), goal_xy[choice], jnp.clip(goal_xy[choice], -goal_lim, goal_lim))
            target = jnp.concatenate([target_xy[choice], yaws[choice, :1]])
            goal = jnp.concatenate([goal_xy, yaws[choice, 1:2]])
            return target, jnp.zeros((0, 3)), goal

        m = self.num_obstacles
        obstacle_lim = limit - obstacle_r
        obstacle_xy = jax.random.uniform(keys[3], (tries, m, 2), minval=-1.0, maxval=1.0) * obstacle_lim[:, None]
        goal_lim = limit - target_r
        goal_xy = jax.random.uniform(keys[4], (tries, 2), minval=-goal_lim, maxval=goal_lim)
        if cfg.blocked_fraction > 0:
            # Blocked candidates first, the uniform ones after: a layout that wants its path blocked
            # takes the first valid blocked one, and a uniform one where none is valid.
            wants_blocked, target_xy, obstacle_xy, goal_xy, yaws = self._blocking(
                keys[5], target_r, obstacle_r, target_lim, obstacle_lim, target_xy, obstacle_xy, goal_xy, yaws
            )
        centres = jnp.concatenate([target_xy[:, None], obstacle_xy], 1)  # [tries, 1 + m, 2]
        radii = jnp.concatenate([target_r[None], obstacle_r])
        gap = jnp.linalg.norm(centres[:, :, None] - centres[:, None, :], axis=-1)
        clear = gap > radii[:, None] + radii[None, :]
        clear = clear | jnp.eye(1 + m, dtype=bool)
        goal_gap = jnp.linalg.norm(goal_xy[:, None] - obstacle_xy, axis=-1)
        ok = jnp.all(clear, (1, 2)) & jnp.all(goal_gap > target_r + obstacle_r, -1)
        ok &= jnp.linalg.norm(goal_xy - target_xy, axis=-1) > cfg.goal_threshold
        if cfg.blocked_fraction > 0:  # blocked goals and blockers may fall off the table
            ok &= jnp.all(jnp.abs(goal_xy) <= goal_lim, -1)
            ok &= jnp.all(jnp.abs(obstacle_xy) <= obstacle_lim[:, None], (1, 2))
            ok &= wants_blocked | (jnp.arange(len(ok)) >= len(ok) - tries)
        choice = jnp.argmax(ok)
        target = jnp.concatenate([target_xy[choice], yaws[choice, :1]])
        goal = jnp.concatenate([goal_xy[choice], yaws[choice, 1:2]])
        obstacles = jnp.concatenate([obstacle_xy[choice], yaws[choice, 2:, None]], -1)
        return target, obstacles, goal

    def sample_scene(self, key, name: str = "sampled") -> Scene:
        """A scene drawn as the environment draws its episodes (:meth:`sample_params` and
        :meth:`sample_layout`): sizes, masses, friction and poses, for the plain-MuJoCo twin."""
        params_key, layout_key = jax.random.split(key)
        params = self.sample_params(params_key)
        target, obstacles, goal = self.sample_layout(layout_key, params)
        params, target, obstacles, goal = jax.tree.map(np.asarray, (params, target, obstacles, goal))
        placed = []
        for kind, size, pose, mass in zip(params.obstacle_kind, params.obstacle_size, obstacles, params.obstacle_mass):
            if kind == ShapeKind.CYLINDER:
                shape, size = "cylinder", (float(size[0]), float(size[2]))
            else:
                shape = "cube" if size[0] == size[1] else "cuboid"
                size = tuple(float(s) for s in size)
            placed.append(Obstacle(shape, size, tuple(float(p) for p in pose), float(mass)))
        return Scene(
            name=name,
            target_size=tuple(float(s) for s in params.target_size),
            target_pose=tuple(float(p) for p in target),
            goal=tuple(float(g) for g in goal),
            obstacles=tuple(placed),
            friction=float(params.friction),
            target_mass=float(params.target_mass),
        )

    def _blocking(self, key, target_r, obstacle_r, target_lim, obstacle_lim, target_xy, obstacle_xy, goal_xy, yaws):
        """Whether the layout wants its path blocked (probability ``blocked_fraction``), and the
        candidate layouts: BLOCKED_TRIES blocked ones (a goal 0.25-0.4 m from the target, the first
        obstacle on the line between them where its bounding circle clears the target's at both
        ends) before the given uniform ones. Few blocked candidates fit on the table, hence their
        number."""
        tries = BLOCKED_TRIES
        keys = jax.random.split(key, 8)
        wants_blocked = jax.random.bernoulli(keys[0], self.config.blocked_fraction)
        start = jax.random.uniform(keys[1], (tries, 2), minval=-target_lim, maxval=target_lim)
        distance = jax.random.uniform(keys[2], (tries, 1), minval=layouts.GOAL_DISTANCE[0],
                                      maxval=layouts.GOAL_DISTANCE[1])
        heading = jax.random.uniform(keys[3], (tries,), minval=-jnp.pi, maxval=jnp.pi)
        direction = jnp.stack([jnp.cos(heading), jnp.sin(heading)], -1)
        normal = jnp.stack([-jnp.sin(heading), jnp.cos(heading)], -1)
        goal = start + distance * direction
        clearance = target_r + obstacle_r[0]
        low = jnp.maximum(layouts.BLOCKING_ALONG[0], clearance / distance)
        high = jnp.minimum(layouts.BLOCKING_ALONG[1], 1.0 - clearance / distance)
        along = low + jax.random.uniform(keys[4], (tries, 1)) * jnp.maximum(high - low, 0.0)
        offset = jax.random.uniform(keys[5], (tries, 1), minval=-layouts.BLOCKING_OFFSET,
                                    maxval=layouts.BLOCKING_OFFSET)
        blocker = start + along * distance * direction + offset * normal
        others = jax.random.uniform(keys[6], (tries, *obstacle_xy.shape[1:]), minval=-1.0, maxval=1.0)
        others = others * obstacle_lim[:, None]
        obstacles = others.at[:, 0].set(blocker)
        blocked_yaws = jax.random.uniform(keys[7], (tries, yaws.shape[1]), minval=-jnp.pi, maxval=jnp.pi)
        return (
            wants_blocked,
            jnp.concatenate([start, target_xy]),
            jnp.concatenate([obstacles, obstacle_xy]),
            jnp.concatenate([goal, goal_xy]),
            jnp.concatenate([blocked_yaws, yaws]),
        )

    # ----------------------------------------------------------------------------- physics
    def model_for(self, params):
        return model_lib.apply_params_mjx(self.mjx_model, self.index, params, self.nominal_meshes)

    def place(self, params, target_pose, obstacle_poses, num_worlds: int = 1) -> mjx.Data:
        """Fresh physics data with the objects resting at the given poses and the drive at rest
        with the tip at ``model.TIP_HOME``; with the arm, the objects have settled for
        ``placement_substeps`` (see :meth:`_settle`).

        ``num_worlds`` is the size of the batch this environment will be stepped in: MJX-Warp's
        contact buffers are shared by the batch (see :meth:`batch_axes`).
        """
        idx = self.index
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[idx.target_qpos : idx.target_qpos + 7].set(
            free_joint_qpos(target_pose, params.target_size[2])
        )
        for i, adr in enumerate(idx.obstacle_qpos):
            qpos = qpos.at[adr : adr + 7].set(
                free_joint_qpos(obstacle_poses[i], params.obstacle_size[i, 2])
            )
        home, home_ctrl = self.drive.home()
        qpos = qpos.at[jnp.asarray(idx.drive_qpos)].set(home)
        # No forward pass needed: observations read qpos, and mjx.step starts with one.
        if self.config.impl == "warp":
            data = mjx.make_data(
                self.mj_model,
                impl="warp",
                naconmax=num_worlds * self.contacts_per_env,
                njmax=self.constraints_per_env,
            )
        else:
            data = mjx.make_data(self.mj_model)
        data = data.replace(qpos=qpos, ctrl=home_ctrl)
        if self.placement_substeps:
            data = self._settle(params, data)
        return data

    def _settle(self, params, data):
        """``data`` after the objects rested on the table for ``placement_substeps``, the drive
        still, as they rest in the twin while its arm approaches: struck straight after placement,
        the objects have not settled on the table and the engines part (docs/experiments.md).
        ``AutoReset`` places every environment at every step, so the rest costs each batched
        strike its substeps."""
        model = self.model_for(params)
        return jax.lax.scan(lambda d, _: (mjx.step(model, d), None), data, None, length=self.placement_substeps)[0]

    def object_poses(self, data):
        """Target pose [3] and obstacle poses [M, 3] (x, y, yaw) from physics data."""
        idx = self.index

        def pose(adr):
            return planar_poses(data.qpos[adr : adr + 7])

        target = pose(idx.target_qpos)
        obstacles = jnp.stack([pose(a) for a in idx.obstacle_qpos]) if idx.obstacle_qpos else jnp.zeros((0, 3))
        return target, obstacles

    def diverged(self, data):
        """Whether the physics blew up (``sim.model.physics_diverged``: non-finite, or finite far
        beyond any real motion); the environment's step and the planners that simulate strikes
        all judge a strike by this."""
        target, obstacles = self.object_poses(data)
        object_xy = jnp.concatenate([target[None, :2], obstacles[:, :2]])
        return model_lib.physics_diverged(data.qpos, data.qvel, object_xy)

    def strike_commands(self, params, data, action):
        """Decode one strike into physics inputs: ``(data, ctrls [substeps, nu], decoded, blocked)``.

        ``data`` has the drive at rest with the tip at the pre-strike point; ``ctrls`` are the
        servo commands of every substep (stroke, then hold while the objects settle). A strike the
        arm cannot reach, or whose start lies on an obstacle, is not executed: the drive stays home.
        """
        target, obstacles = self.object_poses(data)
        decoded = strike_lib.decode_strike(target, params.target_size, action, self.config.strike, self.timestep)
        pre_strike = strike_lib.pre_strike_position(decoded, self.config.strike, self.timestep)
        blocked = jnp.any(
            strike_lib.tip_start_blocked(
                pre_strike,
                params.obstacle_kind,
                obstacles,
                params.obstacle_size,
                params.obstacle_present,
                self.config.strike,
            )
        )
        start, ctrls, start_reachable = self.drive.strike(decoded, pre_strike, self.settle_substeps)
        decoded = decoded.replace(reachable=decoded.reachable & start_reachable)
        executed = decoded.reachable & ~blocked
        home, home_ctrl = self.drive.home()
        data = self._rest_drive(data, jnp.where(executed, start, home), jnp.where(executed, ctrls[0], home_ctrl))
        ctrls = jnp.where(executed, ctrls, home_ctrl)
        return data, ctrls, decoded, blocked

    def _rest_drive(self, data, position, ctrl):
        """``data`` with the drive at rest at ``position`` and servo command ``ctrl``."""
        drive_qpos = jnp.asarray(self.index.drive_qpos)
        drive_qvel = jnp.asarray(self.index.drive_qvel)
        return data.replace(
            qpos=data.qpos.at[drive_qpos].set(position),
            qvel=data.qvel.at[drive_qvel].set(0.0),
            ctrl=ctrl,
        )

    def run_strike(self, params, data, action):
        """Simulate one strike. Returns (data, decoded, blocked); see :meth:`strike_commands`."""
        model = self.model_for(params)
        data, ctrls, decoded, blocked = self.strike_commands(params, data, action)

        def substep(data, ctrl):
            return mjx.step(model, data.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(substep, data, ctrls)
        data = self._rest_drive(data, *self.drive.home())
        return data, decoded, blocked

    # ------------------------------------------------------------------------ observations
    def observe(self, data, params, goal):
        target, obstacles = self.object_poses(data)
        return observation.observe(
            self.config.task, self.config.render_heightmap, target, obstacles, goal,
            params.target_size, params.obstacle_kind, params.obstacle_size,
        )

    heightmap = staticmethod(observation.heightmap)

    # ----------------------------------------------------------------------- reset and step
    def reset(self, key, num_worlds: int = 1) -> State:
        """A fresh episode; ``num_worlds`` as in :meth:`place`."""
        key, params_key, layout_key = jax.random.split(key, 3)
        params = self.sample_params(params_key)
        target, obstacles, goal = self.sample_layout(layout_key, params)
        data = self.place(params, target, obstacles, num_worlds)
        obs = self.observe(data, params, goal)
        zero = jnp.zeros(())
        false = jnp.zeros((), bool)
        return State(
            data=data,
            params=params,
            goal=goal,
            obs=obs,
            final_obs=obs,
            reward=zero,
            done=false,
            terminal=false,
            truncated=false,
            valid=jnp.ones((), bool),
            metrics={
                "success": false,
                "out_of_bounds": false,
                "unreachable": false,
                "blocked": false,
                "diverged": false,
                "goal_distance": jnp.linalg.norm(target[:2] - goal[:2]),
                "obstacle_displacement": zero,
                "obstacle_moved": jnp.zeros((self.num_obstacles,), jnp.float32),
                "collided": false,
            },
            info={
                "key": key,
                "obstacles_start": obstacles,
                "strikes": jnp.zeros((), jnp.int32),
                "episode_return": zero,
                "episode_strikes": jnp.zeros((), jnp.int32),
                "episode_success": false,
                "diverged_count": jnp.zeros((), jnp.int32),
            },
        )

    def batch_axes(self, state: State) -> State:
        """The vmap axes of a batch of states: 0 everywhere except the physics buffers that the
        batch shares (None; MJX-Warp only)."""
        return jax.tree.map(lambda _: 0, state).replace(data=data_batch_axes(state.data))

    def num_worlds(self, state: State) -> int:
        """How many environments share ``state``'s physics buffers (1 for MJX-JAX)."""
        if self.config.impl != "warp":
            return 1
        return state.data._impl.naconmax // self.contacts_per_env

    def step(self, state: State, action) -> State:
        """One strike. A finished episode is not reset here (``wrappers.AutoReset`` does that);
        ``terminal`` marks goal reached, out of bounds or (under ``end_on_collision``) an obstacle
        disturbed, ``truncated`` the strike limit; where physics diverged (non-finite, or finite
        beyond ``sim.model``'s bounds) the step is marked invalid and done (its metric ``diverged``).
        """
        cfg = self.config
        action = jnp.asarray(action, jnp.int32)
        before_target, before_obstacles = self.object_poses(state.data)
        data, decoded, blocked = self.run_strike(state.params, state.data, action)
        target, obstacles = self.object_poses(data)

        stable = ~self.diverged(data)
        outcome = strike_outcome(
            cfg, before_target, target, data.qpos[self.index.target_qpos + 2],
            before_obstacles, obstacles, state.goal, state.info["obstacles_start"],
        )
        success, out_of_bounds = outcome.success, outcome.out_of_bounds
        distance, displacement = outcome.goal_distance, outcome.obstacle_displacement
        reward = outcome.reward

        strikes = state.info["strikes"] + 1
        terminal = success | out_of_bounds | outcome.collided
        truncated = (strikes >= cfg.max_strikes) & ~terminal
        reward = jnp.where(stable, reward, 0.0)
        terminal = terminal & stable
        truncated = truncated & stable
        done = terminal | truncated | ~stable
        final_obs = self.observe(data, state.params, state.goal)
        final_obs = jax.tree.map(lambda x: jnp.where(stable, x, jnp.zeros_like(x)), final_obs)
        episode_return = state.info["episode_return"] + reward

        return state.replace(
            data=data,
            obs=final_obs,
            final_obs=final_obs,
            reward=reward,
            done=done,
            terminal=terminal,
            truncated=truncated,
            valid=stable,
            metrics={
                "success": success & stable,
                "out_of_bounds": out_of_bounds & stable,
                "unreachable": ~decoded.reachable,
                "blocked": blocked,
                "diverged": ~stable,
                "goal_distance": jnp.where(stable, distance, 0.0),
                "obstacle_displacement": jnp.where(stable, displacement, 0.0),
                "obstacle_moved": jnp.where(stable, outcome.obstacle_moved, 0.0),
                "collided": outcome.collided & stable,
            },
            info={
                **state.info,
                "strikes": strikes,
                "episode_return": episode_return,
                "episode_strikes": jnp.where(done, strikes, state.info["episode_strikes"]),
                "episode_success": jnp.where(done, success & stable, state.info["episode_success"]),
                "diverged_count": state.info["diverged_count"] + (~stable).astype(jnp.int32),
            },
        )


class StrikeEnv(Batched):
    """The batched, auto-resetting environment: ``reset(keys [N, 2])`` and
    ``step(state, actions [N])`` over :class:`SingleStrikeEnv`; its attributes (``config``,
    ``num_actions``, ``place``...) are the task's."""

    def __init__(self, config: EnvConfig = EnvConfig()):
        super().__init__(AutoReset(SingleStrikeEnv(config)))
