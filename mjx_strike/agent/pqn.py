"""Parallel Q-learning (PQN; Gallici et al., "Simplifying Deep Temporal Difference Learning", 2024):
Q-learning on the strikes just taken by the whole batch, without a replay buffer or a target
network.

Every iteration the batch strikes ``strikes_per_iteration`` times with the online network; each
strike's target is its λ-return (:func:`lambda_returns`), bootstrapped from the greedy value of the
network that acted; then ``epochs`` passes over the iteration's strikes, each in ``minibatches``
shuffled minibatches, take one gradient step each. What keeps this stable without a target network
is normalisation of every hidden layer (the networks' "layer" normalisation) and the many
environments, whose strikes are far less correlated than one environment's.

The learner shares the double-DQN learner's settings where they mean the same (discount, learning
rate, Huber loss, gradient clip, epsilon schedule: ``dqn.DQNConfig``) and adds its own
(:class:`PQNConfig`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import optax

from mjx_strike import flags
from mjx_strike.agent import dqn
from mjx_strike.agent.networks import apply_q


@dataclasses.dataclass(frozen=True)
class PQNConfig:
    """PQN's own settings: the λ of its returns and how its updates cut an iteration's strikes."""

    td_lambda: float = flags.option(
        0.65, "lambda of the lambda-returns (0: one-step targets, 1: returns to the iteration's end)",
        flag="pqn-lambda", check=flags.unit_interval,
    )
    epochs: int = flags.option(1, "passes over each iteration's strikes", check=flags.positive_integer)
    minibatches: int = flags.option(8, "minibatches of each pass, one gradient step each", check=flags.positive_integer)


@flax.struct.dataclass
class TrainState:
    params: Any  # the one network: acts, learns and values the bootstrap
    batch_stats: Any  # None: PQN's networks normalise with LayerNorm
    opt_state: Any
    step: jax.Array  # int32: gradient steps taken


def create_train_state(variables: dict, config: dqn.DQNConfig) -> TrainState:
    """A train state of the network ``variables`` (``networks.init_network``)."""
    params = variables["params"]
    return TrainState(
        params=params,
        batch_stats=variables.get("batch_stats"),
        opt_state=dqn.make_optimizer(config).init(params),
        step=jnp.zeros((), jnp.int32),
    )


def lambda_returns(reward, next_value, terminal, done, valid, discount: float, td_lambda: float):
    """λ-returns [T, N] of T strikes of N environments, the last bootstrapped from its next value.

    G_t = r_t + discount * (1 - terminal_t) * ((1 - λ) * v_t + λ * G_{t+1}), where v_t is the
    greedy value of the observation strike t reached (``next_value``); where strike t ended its
    episode (``done_t``: terminal, truncated, or reset after a blow-up) strike t + 1 belongs to
    another episode and G_t bootstraps from v_t alone, as the last strike does. Where strike
    t + 1 is invalid (its physics diverged) G_t bootstraps from v_t alone too, so that no value of
    a blown-up strike reaches another strike's return.
    """
    reward = jnp.asarray(reward, jnp.float32)
    not_terminal = 1.0 - jnp.asarray(terminal, jnp.float32)
    # The last strike bootstraps from its next value alone, as an episode's end does.
    valid = jnp.asarray(valid, bool)
    next_invalid = jnp.concatenate([~valid[1:], jnp.ones_like(valid[:1])])
    ends_chain = jnp.asarray(done, bool) | next_invalid

    def back(later_return, step):
        r, v, alive, ended = step
        blended = jnp.where(ended, v, (1.0 - td_lambda) * v + td_lambda * later_return)
        g = r + discount * alive * blended
        return g, g

    _, returns = jax.lax.scan(back, next_value[-1], (reward, next_value, not_terminal, ends_chain), reverse=True)
    return returns


def pqn_update(train_state: TrainState, batch: dict, network, config: dqn.DQNConfig, axis_name=None):
    """One gradient step of the Huber loss of Q(s, a) against the λ-returns ``batch["target"]``,
    over the items where ``batch["valid"]`` is true. With ``axis_name`` each device holds a slice
    of the minibatch and the loss, gradients and metrics are averaged over that axis, so every
    device takes the same step."""
    valid = jnp.asarray(batch["valid"], bool)
    obs = dqn.zero_where_invalid(batch["obs"], valid)
    action = jnp.where(valid, batch["action"], 0).astype(jnp.int32)
    targets = jax.lax.stop_gradient(jnp.where(valid, batch["target"], 0.0))

    def loss_of(params):
        q, _ = apply_q(network, dqn.network_variables(params, train_state.batch_stats), obs)
        q_taken = jnp.take_along_axis(q, action[:, None], axis=-1)[:, 0]
        return dqn.masked_huber_loss(q_taken, targets, valid, config.huber_delta, axis_name), q_taken

    (loss, q_taken), grads = jax.value_and_grad(loss_of, has_aux=True)(train_state.params)
    if axis_name is not None:
        loss, grads = jax.lax.pmean((loss, grads), axis_name)
    updates, opt_state = dqn.make_optimizer(config).update(grads, train_state.opt_state, train_state.params)
    new_state = train_state.replace(
        params=optax.apply_updates(train_state.params, updates), opt_state=opt_state, step=train_state.step + 1
    )
    weights = valid.astype(jnp.float32)
    num_valid = jnp.maximum(dqn.batch_total(weights, axis_name), 1.0)
    metrics = {
        "loss": loss,
        "q_mean": dqn.batch_total(weights * q_taken, axis_name) / num_valid,
        "target_mean": dqn.batch_total(weights * targets, axis_name) / num_valid,
        "grad_norm": optax.tree_utils.tree_norm(grads),
        "valid_fraction": jnp.mean(weights) if axis_name is None else jax.lax.pmean(jnp.mean(weights), axis_name),
    }
    return new_state, metrics
