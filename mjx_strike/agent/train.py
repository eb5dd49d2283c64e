"""Jitted training of the two strikers on the MJX environment, by double DQN or PQN, as pure functions.

``make_train(config)`` gives the :class:`TrainFunctions` of a :class:`TrainConfig`:
``init(key)`` gives a :class:`TrainerState`; ``run_chunk(state)`` runs one chunk of training, a
``lax.scan`` over iterations, and returns the new state with a few scalar metrics, so that a host
loop (``mjx_strike.agent.driver``) only logs and checkpoints between chunks; ``train(key)`` is the
whole budget as one pure function, a ``lax.scan`` over chunks, so that
``jax.jit(jax.vmap(fns.train))(keys)`` trains several seeds at once.

One iteration: every training environment strikes ``strikes_per_iteration`` times, epsilon-greedy
on the online network; the transitions go into the device replay buffer; then, once
``learning_starts`` strikes have been taken, ``gradient_steps`` double-DQN updates, each followed by
the soft target update. Epsilon decays with the number of training strikes. Under
``algorithm`` "pqn" there is no buffer: the iteration's strikes, with the greedy value of each
true next observation, give λ-returns that the updates of that iteration learn from
(``mjx_strike.agent.pqn``).

Evaluation rides in the same batched physics step. ``eval_episodes`` extra environments start,
at the beginning of every chunk, from one fixed set of episodes (drawn from ``eval_seed``, the same
for every training seed) and act greedily with the parameters the chunk started from; each counts
its first episode only. A batch of a few thousand environments is latency-bound on a GPU, so the
extra environments cost little, where a separate evaluation rollout would cost as much wall-clock
as ``max_strikes`` training iterations.

The global agent's replay buffer holds what its observation is rendered from (target pose and
goal, object kinds, poses and sizes), never height maps: maps are rendered for the sampled
``obs`` and ``next_obs`` of each batch, and for the current observations when acting.
Bootstrapping uses the true next observation of each strike (``State.final_obs``) and the
``terminal`` flag alone, so truncation by the strike limit still bootstraps.

With ``devices`` N > 1 the training runs data-parallel over a one-axis mesh of N devices
(``mjx_strike.agent.sharding``): every device steps ``num_envs / N`` training and
``eval_episodes / N`` evaluation environments, fills its own replay shard of ``buffer_size / N``
transitions, samples ``batch_size / N`` of each batch from it, and the gradients and metrics are
averaged over the devices (``dqn.dqn_update`` with ``axis_name``), so the parameters stay
replicated and identical.

Physics runs in float32: callers on GPUs should set ``jax_default_matmul_precision`` to
``"highest"`` before tracing (the training command does).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from mjx_strike.agent import dqn, networks, pqn, replay, sharding
from mjx_strike.agent.config import DQN, TrainConfig
from mjx_strike.core.rules import COLLISION_FREE_THRESHOLD
from mjx_strike.core.tasks import LOWLEVEL
from mjx_strike.envs.rollout import Transition
from mjx_strike.envs.strike_env import State, StrikeEnv

# ``init`` runs once per training run, so its program is compiled without XLA's backend
# optimisations, unless its reset simulates: compiled so, the arm's substeps of rest at placement
# run far slower than they compile faster.
ONE_SHOT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}


def init_compiler_options(env) -> dict | None:
    """Compiler options for ``init``: the one-shot ones where its reset runs no physics."""
    return None if env.placement_substeps else ONE_SHOT_COMPILER_OPTIONS


@struct.dataclass
class TrainerState:
    env_state: State  # the training environments, [num_envs]
    # The fixed evaluation episodes, [eval_episodes]; derived from the config, not checkpointed.
    eval_start: State
    learner: dqn.TrainState | pqn.TrainState
    # None under PQN. Items are ``Transition.replay_item`` dicts. With N devices, device d's replay shard is
    # data[d * buffer_size / N:(d + 1) * buffer_size / N]; insert_index and size, the same for every
    # shard, count within one shard.
    buffer: replay.ReplayBuffer
    key: jax.Array  # raw uint32 PRNG key
    strikes: jax.Array  # int32: training strikes taken
    chunk: jax.Array  # int32: chunks done


# What a checkpoint holds of a TrainerState (``eval_start`` is rebuilt by ``init``).
CHECKPOINT_FIELDS = ("env_state", "learner", "buffer", "key", "strikes", "chunk")


class TrainFunctions(NamedTuple):
    """The training functions of one config (see the module docstring); all pure."""

    config: TrainConfig
    init: Callable  # key -> TrainerState (jitted; the state laid out on the mesh)
    run_chunk: Callable  # TrainerState -> (TrainerState, metrics) (jitted)
    train: Callable  # key -> (TrainerState, metrics stacked over chunks): a lax.scan of run_chunk
    rollout_chunk: Callable  # TrainerState -> TrainerState: acting and physics only
    # The updates of one iteration: DQN's (learner, buffer, key), PQN's (learner, strikes [T, N], key)
    # -> (learner, metrics).
    learn: Callable
    network_obs: Callable  # observations as stored -> network input
    state_shapes: TrainerState  # shapes and dtypes of a TrainerState (ShapeDtypeStructs)
    state_shardings: Any  # a TrainerState of NamedShardings; None on one device


def raw_key(key: jax.Array) -> jax.Array:
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return jax.random.key_data(key)
    return key


def all_finite(tree) -> jax.Array:
    """Whether every floating-point value in ``tree`` is finite (a bool scalar)."""
    checks = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree) if jnp.issubdtype(x.dtype, jnp.inexact)]
    return jnp.all(jnp.stack(checks))


def checkpoint_tree(state: TrainerState) -> dict:
    """What a resume checkpoint stores of ``state``."""
    return {name: getattr(state, name) for name in CHECKPOINT_FIELDS}


def policy_variables(state: TrainerState) -> dict:
    """The online network's variables, as ``networks.apply_q`` and ``save_policy`` take them."""
    return dqn.online_variables(state.learner)


def _state_specs(shapes: TrainerState, env: StrikeEnv) -> TrainerState:
    """How a TrainerState lies on the mesh: environments and replay data split over the devices,
    everything else (the physics buffers a batch of environments shares included) replicated."""
    return TrainerState(
        env_state=sharding.split(shapes.env_state, env.state_axes(shapes.env_state)),
        eval_start=sharding.split(shapes.eval_start, env.state_axes(shapes.eval_start)),
        learner=sharding.replicated(shapes.learner),
        buffer=None if shapes.buffer is None else replay.ReplayBuffer(
            data=sharding.split(shapes.buffer.data), insert_index=P(), size=P()
        ),
        key=P(),
        strikes=P(),
        chunk=P(),
    )


def _empty_tracker(n: int, num_obstacles: int) -> dict:
    return {
        "finished": jnp.zeros((n,), bool),
        "success": jnp.zeros((n,), bool),
        "out_of_bounds": jnp.zeros((n,), bool),
        "strikes": jnp.zeros((n,), jnp.int32),
        "goal_distance": jnp.zeros((n,), jnp.float32),
        "obstacle_displacement": jnp.zeros((n,), jnp.float32),
        "obstacle_path": jnp.zeros((n, num_obstacles), jnp.float32),
    }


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
        # Each obstacle's distance travelled: at least its final displacement.
        "obstacle_path": tracker["obstacle_path"] + jnp.where(active[:, None], metrics["obstacle_moved"], 0.0),
    }


def _collision_free(tracker: dict) -> jax.Array:
    """Episodes that reached the goal with no obstacle travelling more than
    ``COLLISION_FREE_THRESHOLD``: collision-free success as evaluation counts it, or stricter
    (an obstacle pushed away and back again counts as moved)."""
    largest = jnp.max(tracker["obstacle_path"], axis=-1, initial=0.0)
    return tracker["success"] & (largest <= COLLISION_FREE_THRESHOLD)


def _summarise(state: TrainerState, outputs: dict, tracker: dict) -> dict:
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
        "diverged_strikes": jnp.sum(outputs["diverged"]),
        "eval_finished": jnp.mean(tracker["finished"].astype(jnp.float32)),
        "eval_success": jnp.mean(tracker["success"].astype(jnp.float32)),
        "eval_collision_free_success": jnp.mean(_collision_free(tracker).astype(jnp.float32)),
        "eval_out_of_bounds": jnp.mean(tracker["out_of_bounds"].astype(jnp.float32)),
        "eval_strikes": jnp.mean(tracker["strikes"].astype(jnp.float32)),
        "eval_goal_distance": jnp.mean(tracker["goal_distance"]),
        "eval_obstacle_displacement": jnp.mean(tracker["obstacle_displacement"]),
        # False once a NaN or an infinity has reached the networks or the optimiser.
        "learner_finite": all_finite(state.learner),
    }
    for name, values in outputs["learn"].items():
        summary[name] = over_updates(values)
    return summary


@functools.lru_cache(maxsize=4)
def make_train(config: TrainConfig) -> TrainFunctions:
    """The :class:`TrainFunctions` of ``config`` (cached per config, so that equal configs share
    compiled functions); ValueError for an impossible config."""
    config.validate()
    env = StrikeEnv(config.env)
    network = networks.make_network(config.agent, config.network_normalization)
    uses_replay = config.algorithm == DQN
    learner_kind = dqn if uses_replay else pqn
    mesh = sharding.make_mesh(config.devices) if config.devices > 1 else None
    axis_name = None if mesh is None else sharding.DEVICE_AXIS

    def network_obs(obs):
        """The network's input for observations as the environment and buffer hold them (leading
        batch axis): the global agent's height maps are rendered here."""
        if config.agent == LOWLEVEL:
            return obs
        maps = jax.vmap(env.heightmap)(obs["object_kinds"], obs["object_poses"], obs["object_sizes"])
        return {"heightmap": maps, "vector": obs["vector"]}

    def q_values(variables, obs):
        with jax.default_matmul_precision(config.network_matmul_precision):
            return networks.apply_q(network, variables, network_obs(obs))[0]

    def learn(learner, buffer: replay.ReplayBuffer, key) -> tuple[Any, dict]:
        """DQN: ``gradient_steps`` double-DQN updates on batches sampled from ``buffer``; metrics are
        averaged over the updates. With several devices this runs inside ``shard_map``: ``buffer``
        is this device's shard, each device samples ``batch_size / devices`` items of every batch
        and the updates average over the devices."""
        local_batch_size = config.dqn.batch_size // config.devices

        def update(learner, step_key):
            items = replay.replay_sample(buffer, step_key, local_batch_size)
            batch = {**items, "obs": network_obs(items["obs"]), "next_obs": network_obs(items["next_obs"])}
            with jax.default_matmul_precision(config.network_matmul_precision):
                return dqn.dqn_update(learner, batch, network, config.dqn, axis_name)

        step_keys = jax.random.split(sharding.device_key(key, axis_name), config.gradient_steps)
        learner, metrics = jax.lax.scan(update, learner, step_keys)
        return learner, jax.tree.map(jnp.mean, metrics)

    def learn_from_strikes(learner, strikes: dict, key) -> tuple[Any, dict]:
        """PQN: the λ-returns of one iteration's strikes ([T, N] items of this device), then
        ``pqn.epochs`` shuffled passes over them in ``pqn.minibatches`` minibatches, one update
        each; metrics are averaged over the updates."""
        returns = pqn.lambda_returns(
            strikes["reward"], strikes["next_value"], strikes["terminal"], strikes["done"], strikes["valid"],
            config.dqn.discount, config.pqn.td_lambda,
        )
        items = {"obs": strikes["obs"], "action": strikes["action"], "target": returns, "valid": strikes["valid"]}
        items = jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), items)
        count = jax.tree.leaves(items)[0].shape[0]
        minibatches = config.pqn.minibatches

        def epoch(learner, epoch_key):
            order = jax.random.permutation(epoch_key, count).reshape((minibatches, -1))

            def update(learner, indices):
                batch = jax.tree.map(lambda x: x[indices], items)
                batch = {**batch, "obs": network_obs(batch["obs"])}
                with jax.default_matmul_precision(config.network_matmul_precision):
                    return pqn.pqn_update(learner, batch, network, config.dqn, axis_name)

            return jax.lax.scan(update, learner, order)

        epoch_keys = jax.random.split(sharding.device_key(key, axis_name), config.pqn.epochs)
        learner, metrics = jax.lax.scan(epoch, learner, epoch_keys)
        return learner, jax.tree.map(jnp.mean, metrics)

    def init_state(key) -> TrainerState:
        key, env_key, network_key = jax.random.split(raw_key(key), 3)
        # One reset for both sets keeps a single copy of the reset program.
        keys = jnp.concatenate(
            [
                jax.random.split(env_key, config.num_envs),
                jax.random.split(jax.random.PRNGKey(config.eval_seed), config.eval_episodes),
            ]
        )
        env_state, eval_start = env.split(env.reset(keys), config.num_envs)
        variables = networks.init_network(config.agent, network_key, config.network_normalization)
        example_item = Transition.example_replay_item(jax.tree.map(lambda x: x[0], env_state.obs))
        return TrainerState(
            env_state=env_state,
            eval_start=eval_start,
            learner=learner_kind.create_train_state(variables, config.dqn),
            buffer=replay.replay_init(example_item, config.buffer_size) if uses_replay else None,
            key=key,
            strikes=jnp.zeros((), jnp.int32),
            chunk=jnp.zeros((), jnp.int32),
        )

    def chunk(state: TrainerState) -> tuple[TrainerState, dict]:
        local_envs = config.num_envs // config.devices
        eval_variables = policy_variables(state)

        def iteration(carry, _):
            state, eval_state, tracker = carry
            key, strike_key, learn_key = jax.random.split(state.key, 3)
            epsilon = dqn.epsilon_at(state.strikes, config.dqn)
            variables = policy_variables(state)

            def strike(carry, step_key):
                env_state, eval_state, tracker = carry
                actions = dqn.epsilon_greedy(step_key, q_values(variables, env_state.obs), epsilon)
                eval_actions = jnp.argmax(q_values(eval_variables, eval_state.obs), axis=-1).astype(jnp.int32)
                stepped = env.step(env.concat(env_state, eval_state), jnp.concatenate([actions, eval_actions]))
                next_env_state, next_eval_state = env.split(stepped, local_envs)
                transition = Transition.of_strike(env_state, actions, next_env_state)
                if uses_replay:
                    item = transition.replay_item()
                else:
                    # The greedy value of the true next observation, by the network that acted: an
                    # own forward pass, as the next strike acts on a fresh episode where this one
                    # ended, and a truncated strike still bootstraps from where it went.
                    next_value = jnp.max(q_values(variables, transition.next_obs), axis=-1)
                    item = {"obs": transition.obs, "action": actions, "reward": transition.reward,
                            "next_value": next_value, "terminal": transition.terminal, "done": transition.done,
                            "valid": transition.valid}
                done = next_env_state.done
                # The step has already reset finished episodes' returns: add this strike's reward
                # to the return before it.
                returns = env_state.info["episode_return"] + next_env_state.reward
                episodes = {
                    "episodes": jnp.sum(done),
                    "successes": jnp.sum(done & next_env_state.metrics["success"]),
                    "return_sum": jnp.sum(jnp.where(done, returns, 0.0)),
                    "strikes_sum": jnp.sum(jnp.where(done, next_env_state.info["episode_strikes"], 0)),
                    "diverged": jnp.sum(~next_env_state.valid),
                }
                tracker = _track_first_episode(tracker, next_eval_state)
                return (next_env_state, next_eval_state, tracker), (item, episodes)

            (env_state, eval_state, tracker), (items, episodes) = jax.lax.scan(
                strike,
                (state.env_state, eval_state, tracker),
                jax.random.split(sharding.device_key(strike_key, axis_name), config.strikes_per_iteration),
            )
            strikes = state.strikes + config.num_envs * config.strikes_per_iteration
            if uses_replay:
                items = jax.tree.map(lambda x: x.reshape((-1, *x.shape[2:])), items)
                buffer = replay.replay_add_batch(state.buffer, items)
                learning = strikes >= config.learning_starts

                def skip(learner, buffer, key):
                    shapes = jax.eval_shape(learn, learner, buffer, key)[1]
                    return learner, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

                learner, learn_metrics = jax.lax.cond(learning, learn, skip, state.learner, buffer, learn_key)
            else:
                buffer, learning = None, jnp.ones((), bool)
                learner, learn_metrics = learn_from_strikes(state.learner, items, learn_key)
            state = state.replace(env_state=env_state, learner=learner, buffer=buffer, key=key, strikes=strikes)
            outputs = {
                **sharding.total(jax.tree.map(jnp.sum, episodes), axis_name),
                "learn": learn_metrics,
                "learning": learning,
                "epsilon": epsilon,
            }
            return (state, eval_state, tracker), outputs

        tracker = _empty_tracker(config.eval_episodes // config.devices, env.num_obstacles)
        (state, _, tracker), outputs = jax.lax.scan(
            iteration, (state, state.eval_start, tracker), None, length=config.iterations_per_chunk
        )
        state = state.replace(chunk=state.chunk + 1)
        return state, _summarise(state, outputs, sharding.gathered(tracker, axis_name))

    def rollout_chunk(state: TrainerState) -> TrainerState:
        """A chunk's strikes on the training environments with acting only (no evaluation
        environments, no insertion, no updates): the baseline that training throughput is
        compared against. Pure: jit it."""
        strikes = config.iterations_per_chunk * config.strikes_per_iteration
        epsilon = dqn.epsilon_at(state.strikes, config.dqn)

        def strike(env_state, step_key):
            actions = dqn.epsilon_greedy(step_key, q_values(policy_variables(state), env_state.obs), epsilon)
            return env.step(env_state, actions), None

        key, rollout_key = jax.random.split(state.key)
        env_state, _ = jax.lax.scan(strike, state.env_state, jax.random.split(rollout_key, strikes))
        return state.replace(env_state=env_state, key=key)

    state_shapes = jax.eval_shape(init_state, jax.random.PRNGKey(0))
    if mesh is None:
        state_shardings = None
        init = jax.jit(init_state, compiler_options=init_compiler_options(env))
        run_chunk = jax.jit(chunk)
        traced_chunk = chunk
    else:
        specs = _state_specs(state_shapes, env)
        state_shardings = sharding.named_shardings(mesh, specs)
        metric_shardings = NamedSharding(mesh, P())
        init = jax.jit(init_state, out_shardings=state_shardings, compiler_options=init_compiler_options(env))
        sharded_chunk = sharding.data_parallel(chunk, mesh, in_specs=(specs,), out_specs=(specs, P()))
        run_chunk = jax.jit(sharded_chunk, out_shardings=(state_shardings, metric_shardings))
        traced_chunk = sharded_chunk

    def train(key) -> tuple[TrainerState, dict]:
        """The whole budget, pure and traceable (jit, vmap over keys); metrics come stacked with a
        leading [num_chunks] axis."""
        return jax.lax.scan(lambda state, _: traced_chunk(state), init_state(key), None, length=config.num_chunks)

    return TrainFunctions(
        config=config,
        init=init,
        run_chunk=run_chunk,
        train=train,
        rollout_chunk=rollout_chunk,
        learn=learn if uses_replay else learn_from_strikes,
        network_obs=network_obs,
        state_shapes=state_shapes,
        state_shardings=state_shardings,
    )
