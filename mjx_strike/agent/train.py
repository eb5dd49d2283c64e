"""Jitted double-DQN training of the two strikers on the MJX environment.

``make_train(config)`` builds a :class:`Trainer`. ``Trainer.init(key)`` gives a
:class:`TrainerState`; ``Trainer.run_chunk(state)`` runs one chunk of training, a jitted
``lax.scan`` over iterations, and returns the new state with a few scalar metrics, so that Python
only logs and checkpoints between chunks. ``Trainer.train(key)`` (also ``trainer(key)``) runs the
whole budget that way; ``Trainer.train_jit(key)`` is the same training as one pure function, so
``jax.jit(jax.vmap(trainer.train_jit))(keys)`` trains several seeds at once.

One iteration: every training environment strikes ``strikes_per_iteration`` times, epsilon-greedy
on the online network; the transitions go into the device replay buffer; then, once
``learning_starts`` strikes have been taken, ``gradient_steps`` double-DQN updates, each followed by
the soft target update. Epsilon decays with the number of training strikes.

Evaluation rides in the same batched physics step. ``eval_episodes`` extra environments start,
at the beginning of every chunk, from one fixed set of episodes (drawn from ``eval_seed``, the same
for every training seed) and act greedily with the parameters the chunk started from; each counts
its first episode only. A batch of a few thousand environments is latency-bound on a GPU (on
an H200, 4x the low-level environments took 1.5x the time; README, results), so the extra
environments cost little, where a separate evaluation rollout would cost as much wall-clock as
``max_strikes`` training iterations.

The global agent's replay buffer holds what its observation is rendered from (target pose and
goal, object kinds, poses and sizes), never height maps: maps are rendered for the sampled
``obs`` and ``next_obs`` of each batch, and for the current observations when acting.
Bootstrapping uses the true next observation of each strike (``State.final_obs``) and the
``terminal`` flag alone, so truncation by the strike limit still bootstraps.

With ``devices`` N > 1 the training runs data-parallel over a one-axis mesh of N devices
(``shard_map``): every device steps ``num_envs / N`` training and ``eval_episodes / N`` evaluation
environments, fills its own replay shard of ``buffer_size / N`` transitions, samples
``batch_size / N`` of each batch from it, and the gradients and metrics are averaged over the
devices (``dqn.dqn_update`` with ``axis_name``), so the parameters stay replicated and identical.

Physics runs in float32: callers on GPUs should set ``jax_default_matmul_precision`` to
``"highest"`` before tracing (``train.py`` does).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
from flax import struct
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from mjx_strike.agent import dqn, networks, replay
from mjx_strike.agent.checkpoint import Checkpoint, unflatten_like
from mjx_strike.envs.strike_env import EnvConfig, State, StrikeEnv

# Strike budgets of the paper's training runs, drawn on learning curves for comparison.
PAPER_BUDGET_STRIKES = {"lowlevel": 5350, "global": 183_000}

# Matrix-product precisions a config may ask for the networks (``jax.default_matmul_precision``).
MATMUL_PRECISIONS = ("default", "bfloat16", "tensorfloat32", "float32", "highest")

# ``init`` runs once per training run, so its program is compiled without XLA's backend
# optimisations: that cut its compile time from 39 s to 6 s on a 2-core CPU.
ONE_SHOT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}

# The mesh axis that environments, replay shards and batches are split over.
DEVICE_AXIS = "devices"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run. Strike counts add up over all training environments.

    ``dqn.epsilon_decay_steps`` counts training strikes. ``iterations_per_chunk`` times
    ``strikes_per_iteration`` must cover ``max_strikes``, so that every evaluation episode ends
    inside the chunk that evaluates it.
    """

    agent: str = "lowlevel"
    num_envs: int = 2048
    total_strikes: int = 200_000
    strikes_per_iteration: int = 1
    gradient_steps: int = 64
    iterations_per_chunk: int = 15
    buffer_size: int = 200_000
    learning_starts: int = 4096
    eval_episodes: int = 256
    eval_seed: int = 20_240_917
    max_strikes: int = 15
    # The global agent's penalty per metre of summed obstacle displacement in a strike.
    collision_penalty: float = EnvConfig.collision_penalty_scale
    # The networks may use faster matrix products than the physics, which needs full float32
    # (TF32 contact solves go wrong on GPUs): TF32 on GPUs, no difference on CPUs.
    network_matmul_precision: str = "tensorfloat32"
    # Devices the environments, the replay buffer and every batch are split over.
    devices: int = 1
    dqn: dqn.DQNConfig = dqn.DQNConfig()

    @property
    def strikes_per_chunk(self) -> int:
        return self.num_envs * self.strikes_per_iteration * self.iterations_per_chunk

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.total_strikes / self.strikes_per_chunk)

    def env_config(self) -> EnvConfig:
        # The global agent's observations leave out the height map; it is rendered where needed.
        return EnvConfig(
            task=self.agent,
            max_strikes=self.max_strikes,
            collision_penalty_scale=self.collision_penalty,
            render_heightmap=False,
        )

    def validate(self) -> None:
        """Raise ValueError naming the first impossible setting."""
        if self.agent not in networks.AGENTS:
            raise ValueError(f"agent must be one of {networks.AGENTS}, got {self.agent!r}")
        positive = (
            "num_envs",
            "total_strikes",
            "strikes_per_iteration",
            "gradient_steps",
            "iterations_per_chunk",
            "buffer_size",
            "eval_episodes",
            "max_strikes",
            "devices",
        )
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if not (math.isfinite(self.collision_penalty) and self.collision_penalty >= 0):
            raise ValueError(f"collision_penalty must be a finite number >= 0, got {self.collision_penalty}")
        inserted = self.num_envs * self.strikes_per_iteration
        if self.buffer_size < inserted:
            raise ValueError(
                f"buffer_size {self.buffer_size} is smaller than the {inserted} transitions one "
                "iteration inserts (num_envs x strikes_per_iteration)"
            )
        if self.learning_starts > self.buffer_size:
            raise ValueError(
                f"learning_starts {self.learning_starts} exceeds buffer_size {self.buffer_size}: "
                "learning would never start"
            )
        if self.iterations_per_chunk * self.strikes_per_iteration < self.max_strikes:
            raise ValueError(
                f"a chunk of {self.iterations_per_chunk} iterations x {self.strikes_per_iteration} "
                f"strikes is shorter than max_strikes {self.max_strikes}: its evaluation episodes "
                "could not finish"
            )
        for name, value in (
            ("num_envs", self.num_envs),
            ("eval_episodes", self.eval_episodes),
            ("buffer_size", self.buffer_size),
            ("batch_size", self.dqn.batch_size),
        ):
            if value % self.devices:
                raise ValueError(
                    f"{name} {value} is not divisible by devices {self.devices}: every device takes an equal share"
                )
        if self.network_matmul_precision not in MATMUL_PRECISIONS:
            raise ValueError(
                f"network_matmul_precision must be one of {MATMUL_PRECISIONS}, got {self.network_matmul_precision!r}"
            )
        d = self.dqn
        if not 0.0 <= d.discount <= 1.0:
            raise ValueError(f"discount must be in [0, 1], got {d.discount}")
        if not 0.0 < d.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {d.tau}")
        if not (math.isfinite(d.learning_rate) and d.learning_rate > 0):
            raise ValueError(f"learning_rate must be a finite number > 0, got {d.learning_rate}")
        if not d.huber_delta > 0:
            raise ValueError(f"huber_delta must be > 0, got {d.huber_delta}")
        if not d.max_grad_norm > 0:
            raise ValueError(f"max_grad_norm must be > 0, got {d.max_grad_norm}")
        if d.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {d.batch_size}")
        for name in ("epsilon_start", "epsilon_end"):
            if not 0.0 <= getattr(d, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(d, name)}")
        if d.epsilon_decay_steps < 0:
            raise ValueError(f"epsilon decay must be >= 0 strikes, got {d.epsilon_decay_steps}")
        self.env_config().validate()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> TrainConfig:
        values = dict(values)
        values["dqn"] = dqn.DQNConfig(**values["dqn"])
        return cls(**values)


def default_config(agent: str) -> TrainConfig:
    """The defaults of ``train.py`` for ``agent``.

    The paper gives the discount (0.9), tau (0.005) and the global agent's budget (183,000
    strikes); the rest was chosen for 2048 environments on one GPU, where the gradient steps per
    iteration trade learning per strike against strikes per second. Measured on one H200 (README,
    results): the low-level agent at 64 steps passed 90 % evaluation success at 61,440 strikes,
    43 s into the run, training at 0.80 of rollout-only strikes/s; the global agent at 16 steps
    reached 97.7 % at 122,880 strikes and trained at 0.70 of rollout-only strikes/s (at 32 steps,
    on an H100: 97.3 % and 0.54).
    """
    if agent == "lowlevel":
        return TrainConfig(
            agent=agent,
            total_strikes=300_000,
            gradient_steps=64,
            dqn=dqn.DQNConfig(epsilon_decay_steps=40_000),
        )
    if agent == "global":
        return TrainConfig(
            agent=agent,
            total_strikes=PAPER_BUDGET_STRIKES["global"],
            gradient_steps=16,
            dqn=dqn.DQNConfig(epsilon_decay_steps=90_000),
        )
    raise ValueError(f"unknown agent {agent!r}; expected one of {networks.AGENTS}")


@struct.dataclass
class TrainerState:
    env_state: State  # the training environments, [num_envs]
    # The fixed evaluation episodes, [eval_episodes]; derived from the config, not checkpointed.
    eval_start: State
    learner: dqn.TrainState
    # With N devices, device d's replay shard is data[d * buffer_size / N:(d + 1) * buffer_size / N];
    # insert_index and size, the same for every shard, count within one shard.
    buffer: replay.ReplayBuffer
    key: jax.Array  # raw uint32 PRNG key
    strikes: jax.Array  # int32: training strikes taken
    chunk: jax.Array  # int32: chunks done


# What a checkpoint holds of a TrainerState (``eval_start`` is rebuilt by ``init``).
CHECKPOINT_FIELDS = ("env_state", "learner", "buffer", "key", "strikes", "chunk")


def raw_key(key: jax.Array) -> jax.Array:
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    return key


def all_finite(tree) -> jax.Array:
    """Whether every floating-point value in ``tree`` is finite (a bool scalar)."""
    checks = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack(checks))


def _concat(a, b):
    return jax.tree.map(lambda x, y: jnp.concatenate([x, y]), a, b)


def _split(tree, n):
    return jax.tree.map(lambda x: x[:n], tree), jax.tree.map(lambda x: x[n:], tree)


class Trainer:
    """Training functions for one :class:`TrainConfig`; see the module docstring."""

    def __init__(self, config: TrainConfig):
        config.validate()
        self.config = config
        self.env = StrikeEnv(config.env_config())
        self.network = networks.make_network(config.agent)
        if config.devices == 1:
            self.axis_name = None
            self._init = jax.jit(self._init_impl)
            self._chunk = self._chunk_impl
        else:
            available = jax.device_count()
            if config.devices > available:
                raise ValueError(f"devices {config.devices} exceeds the {available} devices available")
            self.axis_name = DEVICE_AXIS
            self.mesh = Mesh(jax.devices()[: config.devices], (DEVICE_AXIS,))
            specs = self._state_specs()
            self.state_shardings = jax.tree.map(
                lambda spec: NamedSharding(self.mesh, spec), specs, is_leaf=lambda x: isinstance(x, P)
            )
            self._init = jax.jit(self._init_impl, out_shardings=self.state_shardings)
            # Without the replication check, gradients stay per device for dqn_update to average;
            # the replicated outputs (parameters, key, counters, metrics) are equal on every device.
            self._chunk = jax.shard_map(
                self._chunk_impl, mesh=self.mesh, in_specs=(specs,), out_specs=(specs, P()), check_vma=False
            )
        self._init_compiled = None
        self._run_chunk = jax.jit(self._chunk)
        self._chunk_compiled = None

    def __call__(self, key):
        return self.train(key)

    # --------------------------------------------------------------------------- public API
    def init(self, key) -> TrainerState:
        key = raw_key(key)
        if self._init_compiled is None:
            self._init_compiled = self._init.lower(key).compile(ONE_SHOT_COMPILER_OPTIONS)
        return self._placed(self._init_compiled(key))

    def compile_chunk(self, state: TrainerState) -> float:
        """Compile ``run_chunk`` for ``state`` ahead of time; returns the seconds it took (0 when
        already compiled)."""
        if self._chunk_compiled is not None:
            return 0.0
        start = time.perf_counter()
        self._chunk_compiled = self._run_chunk.lower(self._placed(state)).compile()
        return time.perf_counter() - start

    def run_chunk(self, state: TrainerState) -> tuple[TrainerState, dict]:
        """One chunk of ``iterations_per_chunk`` iterations; returns (state, scalar metrics)."""
        if self._chunk_compiled is None:
            self.compile_chunk(state)
        return self._chunk_compiled(self._placed(state))

    def train(self, key) -> tuple[TrainerState, list[dict]]:
        """The whole budget as a Python loop over jitted chunks; returns the state and one metrics
        dict per chunk."""
        state = self.init(key)
        history = []
        for _ in range(self.config.num_chunks):
            state, metrics = self.run_chunk(state)
            history.append(jax.device_get(metrics))
        return state, history

    def train_jit(self, key) -> tuple[TrainerState, dict]:
        """The same training as :meth:`train`, pure and traceable (jit, vmap over keys); metrics
        come stacked with a leading [num_chunks] axis."""
        state = self._init_impl(raw_key(key))
        return jax.lax.scan(lambda s, _: self._chunk(s), state, None, length=self.config.num_chunks)

    def state_shapes(self) -> TrainerState:
        """The shapes and dtypes of a TrainerState of this config (nothing is computed)."""
        return jax.eval_shape(self._init_impl, jax.random.PRNGKey(0))

    def chunk_memory_bytes(self) -> int:
        """Bytes a chunk allocates on each device besides its input state (its output state and
        XLA's temporary buffers), as the compiled chunk reports them; compile it first
        (:meth:`compile_chunk`)."""
        analysis = self._chunk_compiled.memory_analysis()
        return analysis.output_size_in_bytes + analysis.temp_size_in_bytes - analysis.alias_size_in_bytes

    @staticmethod
    def checkpoint_tree(state: TrainerState) -> dict:
        """What a resume checkpoint stores of ``state``."""
        return {name: getattr(state, name) for name in CHECKPOINT_FIELDS}

    def restore(self, state: TrainerState, checkpoint: Checkpoint) -> TrainerState:
        """``state`` (from :meth:`init`) with the checkpointed fields replaced by ``checkpoint``'s;
        CheckpointError naming the file when the shapes differ."""
        saved = unflatten_like(checkpoint.arrays, self.checkpoint_tree(state), checkpoint.path)
        if self.axis_name is None:
            return state.replace(**jax.device_put(saved))
        return state.replace(**jax.device_put(saved, self.checkpoint_tree(self.state_shardings)))

    def policy_variables(self, state: TrainerState) -> dict:
        """The online network's variables, as ``networks.apply_q`` and ``save_policy`` take them."""
        return dqn.online_variables(state.learner)

    def network_obs(self, obs):
        """The network's input for observations as the environment and buffer hold them (leading
        batch axis): the global agent's height maps are rendered here."""
        if self.config.agent == "lowlevel":
            return obs
        maps = jax.vmap(self.env.heightmap)(obs["object_kinds"], obs["object_poses"], obs["object_sizes"])
        return {"heightmap": maps, "vector": obs["vector"]}

    def q_values(self, variables, obs):
        with jax.default_matmul_precision(self.config.network_matmul_precision):
            return networks.apply_q(self.network, variables, self.network_obs(obs))[0]

    def learn(self, learner: dqn.TrainState, buffer: replay.ReplayBuffer, key) -> tuple[dqn.TrainState, dict]:
        """``gradient_steps`` double-DQN updates on batches sampled from ``buffer``; metrics are
        averaged over the updates. With several devices this runs inside ``shard_map``: ``buffer``
        is this device's shard, each device samples ``batch_size / devices`` items of every batch
        and the updates average over the devices."""
        config = self.config
        local_batch_size = config.dqn.batch_size // config.devices

        def update(learner, step_key):
            items = replay.replay_sample(buffer, step_key, local_batch_size)
            batch = {**items, "obs": self.network_obs(items["obs"]), "next_obs": self.network_obs(items["next_obs"])}
            with jax.default_matmul_precision(config.network_matmul_precision):
                return dqn.dqn_update(learner, batch, self.network, config.dqn, self.axis_name)

        step_keys = jax.random.split(self._device_key(key), config.gradient_steps)
        learner, metrics = jax.lax.scan(update, learner, step_keys)
        return learner, jax.tree.map(jnp.mean, metrics)

    # ------------------------------------------------------------------------------ internals
    def _state_specs(self) -> TrainerState:
        """How a TrainerState lies on the mesh: environments and replay data split over the
        devices, everything else replicated."""
        shapes = self.state_shapes()

        def split(tree):
            return jax.tree.map(lambda _: P(DEVICE_AXIS), tree)

        return TrainerState(
            env_state=split(shapes.env_state),
            eval_start=split(shapes.eval_start),
            learner=jax.tree.map(lambda _: P(), shapes.learner),
            buffer=replay.ReplayBuffer(data=split(shapes.buffer.data), insert_index=P(), size=P()),
            key=P(),
            strikes=P(),
            chunk=P(),
        )

    def _placed(self, state: TrainerState) -> TrainerState:
        """``state`` laid out on the mesh. XLA hands empty arrays (MJX's zero-width fields) back
        replicated whatever their sharding was asked to be; this puts them back, and moves nothing
        else."""
        if self.axis_name is None:
            return state
        return jax.device_put(state, self.state_shardings)

    def _device_key(self, key):
        """A key of this device's own (the key itself on one device)."""
        if self.axis_name is None:
            return key
        return jax.random.fold_in(key, jax.lax.axis_index(self.axis_name))

    def _total(self, tree):
        """Sums over this device's environments added up over all devices."""
        return tree if self.axis_name is None else jax.lax.psum(tree, self.axis_name)

    def _gathered(self, tree):
        """Per-environment arrays of this device's environments, joined over all devices."""
        return tree if self.axis_name is None else jax.lax.all_gather(tree, self.axis_name, tiled=True)

    def _init_impl(self, key) -> TrainerState:
        config = self.config
        key, env_key, network_key = jax.random.split(key, 3)
        # One reset for both sets keeps a single copy of the reset program.
        keys = jnp.concatenate(
            [
                jax.random.split(env_key, config.num_envs),
                jax.random.split(jax.random.PRNGKey(config.eval_seed), config.eval_episodes),
            ]
        )
        env_state, eval_start = _split(self.env.reset(keys), config.num_envs)
        learner = dqn.create_train_state(networks.init_network(config.agent, network_key), config.dqn)
        one_obs = jax.tree.map(lambda x: x[0], env_state.obs)
        example_item = {
            "obs": one_obs,
            "action": jnp.zeros((), jnp.int32),
            "reward": jnp.zeros((), jnp.float32),
            "next_obs": one_obs,
            "terminal": jnp.zeros((), bool),
            "truncated": jnp.zeros((), bool),
            "valid": jnp.zeros((), bool),
        }
        return TrainerState(
            env_state=env_state,
            eval_start=eval_start,
            learner=learner,
            buffer=replay.replay_init(example_item, config.buffer_size),
            key=key,
            strikes=jnp.zeros((), jnp.int32),
            chunk=jnp.zeros((), jnp.int32),
        )

    def _learn_metrics_shape(self, state: TrainerState):
        return jax.eval_shape(self.learn, state.learner, state.buffer, state.key)[1]

    def _chunk_impl(self, state: TrainerState) -> tuple[TrainerState, dict]:
        config = self.config
        local_envs = config.num_envs // config.devices
        eval_variables = self.policy_variables(state)
        learn_metrics_shape = self._learn_metrics_shape(state)

        def iteration(carry, _):
            state, eval_state, tracker = carry
            key, strike_key, learn_key = jax.random.split(state.key, 3)
            epsilon = dqn.epsilon_at(state.strikes, config.dqn)
            variables = self.policy_variables(state)

            def strike(carry, step_key):
                env_state, eval_state, tracker = carry
                actions = dqn.epsilon_greedy(step_key, self.q_values(variables, env_state.obs), epsilon)
                eval_q = self.q_values(eval_variables, eval_state.obs)
                eval_actions = jnp.argmax(eval_q, axis=-1).astype(jnp.int32)
                stepped = self.env.step(_concat(env_state, eval_state), jnp.concatenate([actions, eval_actions]))
                next_env_state, next_eval_state = _split(stepped, local_envs)
                item = {
                    "obs": env_state.obs,
                    "action": actions,
                    "reward": next_env_state.reward,
                    "next_obs": next_env_state.final_obs,
                    "terminal": next_env_state.terminal,
                    "truncated": next_env_state.truncated,
                    "valid": next_env_state.valid,
                }
                done = next_env_state.done
                # The step has already reset finished episodes' returns: add this strike's reward
                # to the return before it.
                returns = env_state.info["episode_return"] + next_env_state.reward
                episodes = {
                    "episodes": jnp.sum(done),
                    "successes": jnp.sum(done & next_env_state.metrics["success"]),
                    "return_sum": jnp.sum(jnp.where(done, returns, 0.0)),
                    "strikes_sum": jnp.sum(jnp.where(done, next_env_state.info["episode_strikes"], 0)),
                    "nonfinite": jnp.sum(~next_env_state.valid),
                }
                tracker = self._track_first_episode(tracker, next_eval_state)
                return (next_env_state, next_eval_state, tracker), (item, episodes)

            (env_state, eval_state, tracker), (items, episodes) = jax.lax.scan(
                strike,
                (state.env_state, eval_state, tracker),
                jax.random.split(self._device_key(strike_key), config.strikes_per_iteration),
            )
            items = jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), items)
            buffer = replay.replay_add_batch(state.buffer, items)
            strikes = state.strikes + config.num_envs * config.strikes_per_iteration
            learning = strikes >= config.learning_starts

            def skip(learner, buffer, key):
                return learner, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), learn_metrics_shape)

            learner, learn_metrics = jax.lax.cond(learning, self.learn, skip, state.learner, buffer, learn_key)
            state = state.replace(env_state=env_state, learner=learner, buffer=buffer, key=key, strikes=strikes)
            outputs = {
                **self._total(jax.tree.map(jnp.sum, episodes)),
                **learn_metrics,
                "learning": learning,
                "epsilon": epsilon,
            }
            return (state, eval_state, tracker), outputs

        tracker = self._empty_tracker()
        (state, _, tracker), outputs = jax.lax.scan(
            iteration, (state, state.eval_start, tracker), None, length=config.iterations_per_chunk
        )
        state = state.replace(chunk=state.chunk + 1)
        return state, self._summarise(state, outputs, self._gathered(tracker), learn_metrics_shape)

    def _empty_tracker(self) -> dict:
        n = self.config.eval_episodes // self.config.devices
        return {
            "finished": jnp.zeros((n,), bool),
            "success": jnp.zeros((n,), bool),
            "out_of_bounds": jnp.zeros((n,), bool),
            "strikes": jnp.zeros((n,), jnp.int32),
            "goal_distance": jnp.zeros((n,), jnp.float32),
            "obstacle_displacement": jnp.zeros((n,), jnp.float32),
        }

    @staticmethod
    def _track_first_episode(tracker: dict, stepped: State) -> dict:
        """Record, for each evaluation environment, how its first episode ended."""
        active = ~tracker["finished"]
        ending = active & stepped.done
        metrics = stepped.metrics

        def at_end(name, value):
            return jnp.where(ending, value, tracker[name])

        return {
            "finished": tracker["finished"] | stepped.done,
            "success": at_end("success", metrics["success"]),
            "out_of_bounds": at_end("out_of_bounds", metrics["out_of_bounds"]),
            "strikes": at_end("strikes", stepped.info["episode_strikes"]),
            "goal_distance": at_end("goal_distance", metrics["goal_distance"]),
            "obstacle_displacement": tracker["obstacle_displacement"]
            + jnp.where(active, metrics["obstacle_displacement"], 0.0),
        }

    def _summarise(self, state, outputs, tracker, learn_metrics_shape) -> dict:
        episodes = jnp.sum(outputs["episodes"])
        per_episode = jnp.maximum(episodes, 1)
        learning = outputs["learning"].astype(jnp.float32)
        updates = jnp.sum(learning)

        def over_updates(values):
            # NaN (null in the metrics file) for a chunk that made no update.
            return jnp.where(updates > 0, jnp.sum(values * learning) / jnp.maximum(updates, 1.0), jnp.nan)

        summary = {
            "chunk": state.chunk,
            "strikes": state.strikes,
            "gradient_steps": state.learner.step,
            "epsilon": outputs["epsilon"][-1],
            "learning_iterations": updates.astype(jnp.int32),
            "episodes": episodes,
            "train_success": jnp.sum(outputs["successes"]) / per_episode,
            "train_return": jnp.sum(outputs["return_sum"]) / per_episode,
            "train_episode_strikes": jnp.sum(outputs["strikes_sum"]) / per_episode,
            "nonfinite_strikes": jnp.sum(outputs["nonfinite"]),
            "eval_finished": jnp.mean(tracker["finished"].astype(jnp.float32)),
            "eval_success": jnp.mean(tracker["success"].astype(jnp.float32)),
            "eval_out_of_bounds": jnp.mean(tracker["out_of_bounds"].astype(jnp.float32)),
            "eval_strikes": jnp.mean(tracker["strikes"].astype(jnp.float32)),
            "eval_goal_distance": jnp.mean(tracker["goal_distance"]),
            "eval_obstacle_displacement": jnp.mean(tracker["obstacle_displacement"]),
            # False once a NaN or an infinity has reached the networks or the optimiser.
            "learner_finite": all_finite(state.learner),
        }
        for name in learn_metrics_shape:
            summary[name] = over_updates(outputs[name])
        return summary

    def rollout_chunk(self, state: TrainerState) -> TrainerState:
        """A chunk's strikes on the training environments with acting only (no evaluation
        environments, no insertion, no updates): the baseline that training throughput is
        compared against. Pure: jit it."""
        config = self.config
        strikes = config.iterations_per_chunk * config.strikes_per_iteration
        epsilon = dqn.epsilon_at(state.strikes, config.dqn)

        def strike(env_state, step_key):
            actions = dqn.epsilon_greedy(step_key, self.q_values(self.policy_variables(state), env_state.obs), epsilon)
            return self.env.step(env_state, actions), None

        key, rollout_key = jax.random.split(state.key)
        env_state, _ = jax.lax.scan(strike, state.env_state, jax.random.split(rollout_key, strikes))
        return state.replace(env_state=env_state, key=key)


@functools.lru_cache(maxsize=4)
def make_train(config: TrainConfig) -> Trainer:
    """The :class:`Trainer` of ``config`` (cached per config, so that equal configs share compiled
    functions). ``make_train(config)(key)`` trains."""
    return Trainer(config)
