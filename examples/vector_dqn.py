"""A small DQN trained on the Gymnasium vector environment, laid out as CleanRL's single-file DQN
is (an argument block, a Q-network, a replay buffer, epsilon-greedy acting, a target network
copied every few updates), with every array kept on JAX's device.

    python examples/vector_dqn.py --num-envs 64 --strikes 20000

It uses only the public API: ``gymnasium.make_vec`` over ``mjx_strike.gym``, then ``reset`` and
``step``. The next observation it learns from is ``info["final_obs"]``, the state the strike
reached, also where the vector environment has already reset that environment (same-step
autoreset); only ``terminated`` stops the bootstrap.
"""

from __future__ import annotations

import argparse
import sys

import flax.linen as nn
import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import optax

import mjx_strike.gym  # noqa: F401  (registers the environments)
from mjx_strike import EnvConfig


class QNetwork(nn.Module):
    actions: int

    @nn.compact
    def __call__(self, obs):
        x = nn.relu(nn.Dense(128)(obs))
        x = nn.relu(nn.Dense(128)(x))
        return nn.Dense(self.actions)(x)


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--num-envs", type=int, default=64, help="environments stepped together")
    parser.add_argument("--strikes", type=int, default=20_000, help="strikes to train for, over all environments")
    parser.add_argument("--max-strikes", type=int, default=EnvConfig.max_strikes, help="strike limit of an episode")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--buffer-size", type=int, default=50_000)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--epsilon-end", type=float, default=0.05, help="epsilon after half of the strikes")
    parser.add_argument("--target-every", type=int, default=50, help="updates between copies of the target network")
    args = parser.parse_args(argv)
    for name in ("num_envs", "strikes", "max_strikes", "buffer_size", "batch_size", "target_every"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be positive, got {getattr(args, name)}")
    return args


def main(argv=None) -> dict:
    args = parse_args(argv)
    envs = gymnasium.make_vec("mjx_strike/StrikeLowLevel-v0", num_envs=args.num_envs, max_strikes=args.max_strikes)
    num_actions = int(envs.single_action_space.n)
    network = QNetwork(num_actions)
    key = jax.random.PRNGKey(args.seed)
    key, init_key = jax.random.split(key)
    obs, _ = envs.reset(seed=args.seed)
    params = network.init(init_key, obs)
    target_params = params
    optimizer = optax.adam(args.learning_rate)
    opt_state = optimizer.init(params)
    obs_size = obs.shape[1]
    buffer = {
        "obs": jnp.zeros((args.buffer_size, obs_size)),
        "action": jnp.zeros((args.buffer_size,), jnp.int32),
        "reward": jnp.zeros((args.buffer_size,)),
        "next_obs": jnp.zeros((args.buffer_size, obs_size)),
        "terminated": jnp.zeros((args.buffer_size,), bool),
    }

    @jax.jit
    def act(params, obs, key, epsilon):
        explore_key, action_key = jax.random.split(key)
        greedy = jnp.argmax(network.apply(params, obs), axis=-1)
        random = jax.random.randint(action_key, greedy.shape, 0, num_actions)
        return jnp.where(jax.random.uniform(explore_key, greedy.shape) < epsilon, random, greedy)

    @jax.jit
    def store(buffer, position, transition):
        rows = (position + jnp.arange(args.num_envs)) % args.buffer_size
        return {name: buffer[name].at[rows].set(transition[name]) for name in buffer}

    @jax.jit
    def update(params, target_params, opt_state, buffer, filled, key):
        rows = jax.random.randint(key, (args.batch_size,), 0, filled)
        batch = {name: value[rows] for name, value in buffer.items()}
        next_q = network.apply(target_params, batch["next_obs"]).max(axis=-1)
        target = batch["reward"] + args.gamma * next_q * (1.0 - batch["terminated"])

        def loss_fn(params):
            q = network.apply(params, batch["obs"])[jnp.arange(args.batch_size), batch["action"]]
            return jnp.mean((q - jax.lax.stop_gradient(target)) ** 2)

        loss, grads = jax.value_and_grad(loss_fn)(params)
        updates, opt_state = optimizer.update(grads, opt_state)
        return optax.apply_updates(params, updates), opt_state, loss

    iterations = max(1, args.strikes // args.num_envs)
    filled = updates = 0
    losses, episodes, successes = [], 0, 0
    for iteration in range(iterations):
        epsilon = max(args.epsilon_end, 1.0 - (1.0 - args.epsilon_end) * iteration / max(1, iterations // 2))
        key, act_key, update_key = jax.random.split(key, 3)
        actions = act(params, obs, act_key, epsilon)
        next_obs, reward, terminated, truncated, info = envs.step(actions)
        transition = {"obs": obs, "action": actions, "reward": reward, "next_obs": info["final_obs"],
                      "terminated": terminated}
        buffer = store(buffer, (iteration * args.num_envs) % args.buffer_size, transition)
        filled = min(args.buffer_size, filled + args.num_envs)
        obs = next_obs
        ended = np.asarray(terminated | truncated)
        episodes += int(ended.sum())
        successes += int(np.asarray(info["success"])[ended].sum())
        if filled >= args.batch_size:
            params, opt_state, loss = update(params, target_params, opt_state, buffer, filled, update_key)
            losses.append(float(loss))
            updates += 1
            if updates % args.target_every == 0:
                target_params = params
        if (iteration + 1) % max(1, iterations // 10) == 0 or iteration + 1 == iterations:
            rate = successes / episodes if episodes else float("nan")
            print(f"strikes {(iteration + 1) * args.num_envs:7d}  epsilon {epsilon:.2f}  episodes {episodes:5d}  "
                  f"success {rate:.2f}  loss {np.mean(losses[-50:]) if losses else float('nan'):.3f}", flush=True)
    envs.close()
    return {"strikes": iterations * args.num_envs, "episodes": episodes, "successes": successes,
            "updates": updates, "losses": losses, "params": params}


if __name__ == "__main__":
    main(sys.argv[1:])
