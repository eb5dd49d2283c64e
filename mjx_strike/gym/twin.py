"""The plain-MuJoCo twin (the whole UR5 arm, one strike a step) as a Gymnasium environment;
:mod:`mjx_strike.gym` says what it observes, takes and reports."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import gymnasium
import jax
import numpy as np
from gymnasium import spaces

from mjx_strike.core import strike as strike_lib
from mjx_strike.core.heightmap import HEIGHTMAP_RESOLUTION
from mjx_strike.core.shapes import ShapeKind
from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.envs.config import EnvConfig
from mjx_strike.envs.mujoco_twin import MujocoStrikeEnv
from mjx_strike.envs.strike_env import SingleStrikeEnv
from mjx_strike.scene.io import load_scenes
from mjx_strike.scene.schema import Scene, SceneError, validate_scene
from mjx_strike.sim import model as model_lib

# Draws of the training distribution tried for one valid scene before giving up.
SCENE_DRAWS = 100
# Bounds of the observation spaces: positions (m) and object sizes and heights (m).
POSE_XY_BOUND = 1.0
OBJECT_SIZE_BOUND = 0.5


def observation_space(task: str, heightmap: bool = True) -> spaces.Space:
    """The observation space of one environment of ``task`` (the global one's height map left out
    where ``heightmap`` is False, as ``EnvConfig.render_heightmap`` does)."""
    # Poses (x, y in metres, yaw in radians): a target struck off the 0.5 m table ends the
    # episode near its edge, far inside these bounds.
    pose_bounds = np.array([POSE_XY_BOUND, POSE_XY_BOUND, np.pi], np.float32)
    vector = spaces.Box(-np.tile(pose_bounds, 2), np.tile(pose_bounds, 2), dtype=np.float32)
    if task == LOWLEVEL:
        return vector
    objects = 1 + model_lib.NUM_OBSTACLE_SLOTS
    poses = np.tile(pose_bounds, (objects, 1))
    fields = {
        "vector": vector,
        "object_kinds": spaces.Box(0, max(ShapeKind), (objects,), np.int32),
        "object_poses": spaces.Box(-poses, poses, dtype=np.float32),
        "object_sizes": spaces.Box(0.0, OBJECT_SIZE_BOUND, (objects, 3), np.float32),
    }
    if heightmap:
        fields["heightmap"] = spaces.Box(
            0.0, OBJECT_SIZE_BOUND, (HEIGHTMAP_RESOLUTION, HEIGHTMAP_RESOLUTION, 1), np.float32
        )
    return spaces.Dict(fields)


def _scenes_of(scene) -> list[Scene] | None:
    if scene is None:
        return None
    if isinstance(scene, Scene):
        return [scene]
    if isinstance(scene, (str, os.PathLike)):
        return load_scenes(Path(scene))
    if isinstance(scene, Sequence) and scene and all(isinstance(s, Scene) for s in scene):
        return list(scene)
    raise TypeError(f"scene must be a Scene, a list of scenes or a scene file, got {type(scene).__name__}")


class StrikeGymEnv(gymnasium.Env):
    """One push-by-strike episode in plain MuJoCo as a Gymnasium environment (see
    :mod:`mjx_strike.gym`). ``task`` is "lowlevel" or "global"; ``max_strikes`` the episode's strike limit."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        task: str = LOWLEVEL,
        scene=None,
        render_mode: str | None = None,
        max_strikes: int = EnvConfig.max_strikes,
        width: int = 480,
        height: int = 360,
    ):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = EnvConfig(task=task, max_strikes=max_strikes)
        self.config.validate()
        self.scenes = _scenes_of(scene)
        if self.scenes is not None:
            for each in self.scenes:
                validate_scene(each)
                if task == GLOBAL and len(each.obstacles) != model_lib.NUM_OBSTACLE_SLOTS:
                    raise SceneError(
                        f"scene {each.name!r}: the global task observes exactly "
                        f"{model_lib.NUM_OBSTACLE_SLOTS} obstacles, the scene has {len(each.obstacles)}"
                    )
        self._sampler = SingleStrikeEnv(self.config)
        self.render_mode, self.width, self.height = render_mode, width, height
        self.action_space = spaces.Discrete(strike_lib.NUM_ACTIONS)
        self.observation_space = observation_space(task)
        self.twin: MujocoStrikeEnv | None = None
        self._renderer = None

    def _draw_scene(self, options) -> Scene:
        if self.scenes is not None:
            name = (options or {}).get("scene")
            if name is None:
                return self.scenes[int(self.np_random.integers(len(self.scenes)))]
            for each in self.scenes:
                if each.name == name:
                    return each
            raise KeyError(f"no scene named {name!r}; the scenes are {[s.name for s in self.scenes]}")
        for _ in range(SCENE_DRAWS):
            key = jax.random.PRNGKey(int(self.np_random.integers(2**31)))
            drawn = self._sampler.sample_scene(key)
            try:
                validate_scene(drawn)
            except SceneError:
                continue
            return drawn
        raise RuntimeError(f"no valid scene in {SCENE_DRAWS} draws of the training distribution")

    def _observation(self):
        obs = self.twin.observe()
        if isinstance(obs, dict):
            return {name: np.asarray(value, self.observation_space[name].dtype) for name, value in obs.items()}
        return np.asarray(obs, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        scene = self._draw_scene(options)
        self.twin = MujocoStrikeEnv(scene, self.config)
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        target, _ = self.twin.object_poses()
        distance = float(np.linalg.norm(target[:2] - np.asarray(scene.goal[:2])))
        return self._observation(), {"scene": scene, "goal_distance": distance}

    def step(self, action):
        if self.twin is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be an integer in [0, {strike_lib.NUM_ACTIONS}), got {action!r}")
        outcome = self.twin.step(int(action))
        terminated = bool(outcome.done)
        truncated = self.twin.strikes >= self.config.max_strikes and not terminated
        info = {
            "success": bool(outcome.success),
            "out_of_bounds": bool(outcome.out_of_bounds),
            "goal_distance": float(outcome.goal_distance),
            "obstacle_displacement": np.asarray(outcome.obstacle_displacement, float),
            "executed": outcome.executed,
            "status": outcome.status,
        }
        return self._observation(), float(outcome.reward), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self.twin is None:
            return None
        import mujoco

        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.twin.model, self.height, self.width)
            except Exception as error:
                raise RuntimeError(
                    f"cannot render: no OpenGL context ({error}); with no display, set MUJOCO_GL=egl or "
                    f"MUJOCO_GL=osmesa before MuJoCo is imported (MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r})"
                ) from error
        self._renderer.update_scene(self.twin.data, camera="side")
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

