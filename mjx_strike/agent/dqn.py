"""Double DQN with a Huber loss and a soft (Polyak) target update.

A batch is a dict of the replay fields of ``mjx_strike.envs.rollout.Transition``
(``REPLAY_FIELDS``, each with a leading batch axis B, observations as
``mjx_strike.agent.networks`` takes them). The learner reads ``obs``, ``action``,
``reward``, ``next_obs``, ``terminal`` (its value is zero: the target is the reward
alone) and, when present, ``valid`` (false items get zero weight and leave no
trace in the update).

Truncation (the strike limit of an episode) is not terminal. A truncated
transition keeps ``terminal`` false and bootstraps from its true next
observation, because the state it reached still has a future; the episode was
only cut short for bookkeeping. So the learner never reads a ``truncated`` flag
(a batch may carry one for logging): only the environment's reset uses it, and
``next_obs`` must be the observation before that reset.

Data-parallel learning: called inside ``shard_map`` with ``axis_name``, each device
holds a slice of the batch, and ``dqn_update`` averages the loss, gradients,
metrics and BatchNorm averages over that axis (``lax.pmean``), so replicated
parameters stay identical on every device and, for networks without BatchNorm,
one step equals the step on the whole batch up to float rounding.
"""

import dataclasses
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax

from mjx_strike import flags
from mjx_strike.agent.networks import apply_q


def _tau(value) -> str | None:
    return None if flags.positive(value) is None and value <= 1 else "must be in (0, 1]"


@dataclasses.dataclass(frozen=True)
class DQNConfig:
    """The learner's settings. Adam at 1e-3 moves each weight by about the rate per step whatever
    the gradient scale, so the +-100 rewards do not call for a smaller rate, and the slow soft
    target (the paper's tau 0.005) already damps the bootstrap. The Huber loss bounds the error
    term; the global-norm clip guards against rare batches with extreme activations. Epsilon
    decays linearly over ``epsilon_decay_steps`` training strikes."""

    discount: float = flags.option(0.9, "discount factor; the paper used 0.9 and mentions 0", check=flags.unit_interval)
    learning_rate: float = flags.option(1e-3, "Adam learning rate", check=flags.positive)
    huber_delta: float = flags.option(1.0, "Huber loss threshold", check=flags.positive)
    tau: float = flags.option(0.005, "soft target update rate, the paper's", check=_tau)
    max_grad_norm: float = flags.option(10.0, "global gradient-norm clip", check=flags.positive)
    batch_size: int = flags.option(256, "transitions per gradient step", check=flags.positive_integer)
    epsilon_start: float = flags.option(1.0, "exploration rate at the start", check=flags.unit_interval)
    epsilon_end: float = flags.option(0.05, "exploration rate after the decay", check=flags.unit_interval)
    epsilon_decay_steps: int = flags.option(10_000, "training strikes of the linear epsilon decay",
                                            flag="epsilon-decay-strikes", check=flags.non_negative_integer)


@flax.struct.dataclass
class TrainState:
    params: Any  # online network: learns, and acts
    target_params: Any  # target network: values the bootstrap
    # BatchNorm running averages of each network (None without BatchNorm). The
    # target keeps its own, soft-updated like its weights, so that they match
    # the activations of the target weights they normalise.
    batch_stats: Any
    target_batch_stats: Any
    opt_state: Any
    step: jax.Array  # int32: gradient steps taken


def make_optimizer(config: DQNConfig) -> optax.GradientTransformation:
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(config.learning_rate))


def create_train_state(variables: dict, config: DQNConfig) -> TrainState:
    """A train state whose target network starts as a copy of ``variables``
    (from ``mjx_strike.agent.networks.init_network``)."""
    params = variables["params"]
    batch_stats = variables.get("batch_stats")
    return TrainState(
        params=params,
        target_params=params,
        batch_stats=batch_stats,
        target_batch_stats=batch_stats,
        opt_state=make_optimizer(config).init(params),
        step=jnp.zeros((), jnp.int32),
    )


def network_variables(params, batch_stats) -> dict:
    if batch_stats is None:
        return {"params": params}
    return {"params": params, "batch_stats": batch_stats}


def online_variables(train_state) -> dict:
    """The variables to act with: ``apply_q(network, online_variables(s), obs)``, of a state of
    either learner (this one's or ``pqn.TrainState``: both hold ``params`` and ``batch_stats``)."""
    return network_variables(train_state.params, train_state.batch_stats)


def double_dqn_targets(q_next_online, q_next_target, reward, terminal, discount):
    """y = r + discount * (1 - terminal) * Q_target(s', argmax_a' Q_online(s', a')).

    The online network picks the next action and the target network values it,
    which reduces the overestimation that comes from maximising over one noisy estimate.
    """
    next_action = jnp.argmax(q_next_online, axis=-1)
    next_value = jnp.take_along_axis(q_next_target, next_action[:, None], axis=-1)[:, 0]
    not_terminal = 1.0 - jnp.asarray(terminal, jnp.float32)
    return jnp.asarray(reward, jnp.float32) + discount * not_terminal * next_value


def batch_total(values, axis_name=None):
    """The sum of ``values`` over the whole batch: over all shards of ``axis_name``, when given."""
    total = jnp.sum(values)
    return total if axis_name is None else jax.lax.psum(total, axis_name)


def masked_huber_loss(predictions, targets, valid, delta, axis_name=None):
    """Mean Huber loss over the items where ``valid`` is true (0 when none are).

    With ``axis_name`` the batch is split over that axis: each shard returns its
    share scaled by the number of shards, so that the pmean over shards (of the
    loss and of its gradients) is the mean over the whole batch.
    """
    weights = jnp.asarray(valid, jnp.float32)
    losses = optax.losses.huber_loss(predictions, targets, delta=delta)
    count = jnp.maximum(batch_total(weights, axis_name), 1.0)
    if axis_name is None:
        return jnp.sum(weights * losses) / count
    return jax.lax.axis_size(axis_name) * jnp.sum(weights * losses) / count


def zero_where_invalid(tree, valid):
    """``tree`` (leaves with a leading batch axis) with the items where ``valid`` is False zeroed:
    masking a loss alone is not enough, as a NaN input still turns the masked gradient into
    0 * NaN = NaN."""

    def zeroed(x):
        keep = valid.reshape(valid.shape + (1,) * (x.ndim - 1))
        return jnp.where(keep, x, jnp.zeros((), x.dtype))

    return jax.tree_util.tree_map(zeroed, tree)


def neutralise_invalid(batch: dict) -> dict:
    """The batch with the invalid items replaced by finite dummies (zero
    observations and reward, terminal, action 0), with ``valid`` always present.

    Masking the loss alone is not enough: a NaN input still turns the masked
    gradient into 0 * NaN = NaN.
    """
    valid = jnp.asarray(batch.get("valid", jnp.ones_like(batch["reward"], bool)), bool)
    return {
        **batch,
        "obs": zero_where_invalid(batch["obs"], valid),
        "next_obs": zero_where_invalid(batch["next_obs"], valid),
        "action": jnp.where(valid, batch["action"], 0).astype(jnp.int32),
        "reward": zero_where_invalid(jnp.asarray(batch["reward"], jnp.float32), valid),
        "terminal": jnp.where(valid, jnp.asarray(batch["terminal"], bool), True),
        "valid": valid,
    }


def compute_targets(train_state: TrainState, batch: dict, network, discount: float):
    """Double-DQN targets of ``batch``; both networks use their running averages."""
    q_next_online, _ = apply_q(network, online_variables(train_state), batch["next_obs"])
    q_next_target, _ = apply_q(
        network, network_variables(train_state.target_params, train_state.target_batch_stats), batch["next_obs"]
    )
    targets = double_dqn_targets(q_next_online, q_next_target, batch["reward"], batch["terminal"], discount)
    return jax.lax.stop_gradient(targets)


def dqn_loss(params, batch_stats, batch: dict, targets, network, huber_delta: float, axis_name=None):
    """Huber loss of Q_online(s, a) against ``targets``, averaged over valid items
    (this shard's share of it with ``axis_name``, see ``masked_huber_loss``).

    Returns (loss, (new_batch_stats, q_taken)). BatchNorm runs in training mode
    with statistics of the valid items only (of all items when none of this
    device's items is valid: its statistics are this device's own, and an empty
    mask would make them NaN).
    """
    valid = jnp.asarray(batch["valid"], bool)
    stats_mask = valid | ~jnp.any(valid)
    q, new_batch_stats = apply_q(
        network, network_variables(params, batch_stats), batch["obs"], train=True, mask=stats_mask
    )
    q_taken = jnp.take_along_axis(q, batch["action"][:, None].astype(jnp.int32), axis=-1)[:, 0]
    loss = masked_huber_loss(q_taken, targets, valid, huber_delta, axis_name)
    return loss, (new_batch_stats, q_taken)


def dqn_update(train_state: TrainState, batch: dict, network, config: DQNConfig, axis_name=None):
    """One gradient step on ``batch``, then the soft target update
    target <- tau * online + (1 - tau) * target (weights and BatchNorm averages).

    With ``axis_name`` (inside ``shard_map``, ``train_state`` replicated, ``batch`` this
    device's slice of the global batch) the loss, gradients, metrics and new
    BatchNorm averages are averaged over that axis before the optimiser step,
    so every device takes the same step. Without BatchNorm that step is the
    one-device step on the whole batch; BatchNorm layers normalise each device's
    slice with its own statistics, as with a smaller batch.
    """
    batch = neutralise_invalid(batch)
    targets = compute_targets(train_state, batch, network, config.discount)
    (loss, (new_batch_stats, q_taken)), grads = jax.value_and_grad(dqn_loss, has_aux=True)(
        train_state.params, train_state.batch_stats, batch, targets, network, config.huber_delta, axis_name
    )
    if axis_name is not None:
        loss, grads, new_batch_stats = jax.lax.pmean((loss, grads, new_batch_stats), axis_name)
    updates, opt_state = make_optimizer(config).update(grads, train_state.opt_state, train_state.params)
    params = optax.apply_updates(train_state.params, updates)
    new_state = TrainState(
        params=params,
        target_params=optax.incremental_update(params, train_state.target_params, config.tau),
        batch_stats=new_batch_stats,
        target_batch_stats=optax.incremental_update(new_batch_stats, train_state.target_batch_stats, config.tau),
        opt_state=opt_state,
        step=train_state.step + 1,
    )
    weights = batch["valid"].astype(jnp.float32)
    num_valid = jnp.maximum(batch_total(weights, axis_name), 1.0)
    metrics = {
        "loss": loss,
        "q_mean": batch_total(weights * q_taken, axis_name) / num_valid,
        "target_mean": batch_total(weights * targets, axis_name) / num_valid,
        "grad_norm": optax.tree_utils.tree_norm(grads),
        "valid_fraction": jnp.mean(weights) if axis_name is None else jax.lax.pmean(jnp.mean(weights), axis_name),
    }
    return new_state, metrics


def epsilon_at(step, config: DQNConfig):
    """Linear decay from epsilon_start to epsilon_end over epsilon_decay_steps, then flat."""
    fraction = jnp.clip(jnp.asarray(step, jnp.float32) / max(config.epsilon_decay_steps, 1), 0.0, 1.0)
    return config.epsilon_start + fraction * (config.epsilon_end - config.epsilon_start)


def epsilon_greedy(key: jax.Array, q_values: jax.Array, epsilon) -> jax.Array:
    """int32 actions [B]: uniform over the actions with probability epsilon, else argmax."""
    explore_key, action_key = jax.random.split(key)
    greedy = jnp.argmax(q_values, axis=-1).astype(jnp.int32)
    random_actions = jax.random.randint(action_key, greedy.shape, 0, q_values.shape[-1], dtype=jnp.int32)
    explore = jax.random.uniform(explore_key, greedy.shape) < epsilon
    return jnp.where(explore, random_actions, greedy)
