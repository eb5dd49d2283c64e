"""Q-networks of the two strikers.

Observations are pytrees with one leading batch axis:

- "lowlevel" (scene-agnostic controller): an array [B, 6] holding
  (x, y, yaw, goal x, goal y, goal yaw) of the target, table frame.
- "global" (scene-aware agent): a dict {"heightmap": [B, 224, 224, 1],
  "vector": [B, 6]}. A single dict rather than two arguments, so that one
  observation pytree flows unchanged through the replay buffer, the batch and
  ``apply_q`` for both agents.

Both networks return Q-values [B, 16], one per strike direction 2*pi*i/16.

Each network comes with a normalisation (:data:`NORMALIZATIONS`): the paper's networks are the
defaults (BatchNorm in the global agent's CNN, none in the low-level MLP); "layer" puts a
LayerNorm after every hidden layer of either, as PQN learns without a target network
(``mjx_strike.agent.pqn``). A set of variables tells which it belongs to
(:func:`normalization_of`), so a policy file needs no extra field for it.
"""

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from mjx_strike.core.heightmap import HEIGHTMAP_RESOLUTION
from mjx_strike.core.strike import NUM_ACTIONS
from mjx_strike.core.tasks import TASKS

POSE_GOAL_DIM = 6
HEIGHTMAP_SHAPE = (HEIGHTMAP_RESOLUTION, HEIGHTMAP_RESOLUTION, 1)
AGENTS = TASKS

# How hidden layers are normalised: BatchNorm (the global CNN's, the paper's), LayerNorm, none.
NORMALIZATIONS = ("batch", "layer", "none")
# The paper's networks: the normalisation of each agent's network unless one is asked for.
DEFAULT_NORMALIZATION = {"lowlevel": "none", "global": "batch"}

# Momentum of the BatchNorm running averages: 0.9 tracks the statistics of a
# network that keeps changing under DQN within ~10 updates (flax's 0.99 lags ~100).
BATCH_NORM_MOMENTUM = 0.9


def encode_pose_goal(vector: jax.Array) -> jax.Array:
    """(x, y, yaw, gx, gy, gyaw) -> (x, y, cos yaw, sin yaw, gx, gy, cos gyaw, sin gyaw).

    A raw yaw jumps by 2*pi where it wraps, so two almost identical poses would
    look far apart to the network; (cos, sin) is continuous and one-to-one.
    """
    vector = jnp.asarray(vector, jnp.float32)
    yaw, goal_yaw = vector[..., 2], vector[..., 5]
    return jnp.stack(
        [
            vector[..., 0],
            vector[..., 1],
            jnp.cos(yaw),
            jnp.sin(yaw),
            vector[..., 3],
            vector[..., 4],
            jnp.cos(goal_yaw),
            jnp.sin(goal_yaw),
        ],
        axis=-1,
    )


class LowLevelQNetwork(nn.Module):
    """MLP 128-128-16 (ReLU, ReLU, linear) on the encoded 6-d pose and goal; with
    ``normalization`` "layer" a LayerNorm before each ReLU."""

    hidden_sizes: Sequence[int] = (128, 128)
    num_actions: int = NUM_ACTIONS
    normalization: str = "none"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = encode_pose_goal(obs)
        for i, width in enumerate(self.hidden_sizes):
            x = nn.relu(_layer_norm(self.normalization, f"hidden_norm_{i}", nn.Dense(width, name=f"hidden_{i}")(x)))
        return nn.Dense(self.num_actions, name="q_values")(x)


def _layer_norm(normalization: str, name: str, x: jax.Array) -> jax.Array:
    """``x`` through a LayerNorm named ``name`` where ``normalization`` is "layer", else unchanged."""
    return nn.LayerNorm(name=name)(x) if normalization == "layer" else x


class HeightMapEncoder(nn.Module):
    """CNN1: 3 x (conv -> BatchNorm -> ReLU -> 2x2 max pool), 224x224x1 -> 13x13x64; with
    ``normalization`` "layer" a LayerNorm over the features of each map position takes BatchNorm's place.

    Spatial size, out = floor((in - kernel) / stride) + 1 for VALID padding:
      conv 5x5 stride 2 VALID: (224 - 5) // 2 + 1 = 110;  pool: 110 // 2 = 55
      conv 3x3 stride 1 VALID:  55 - 3 + 1        =  53;  pool:  53 // 2 = 26
      conv 3x3 stride 1 SAME:                         26;  pool:  26 // 2 = 13
    The stride-2 first layer keeps the full-resolution convolution cheap.
    """

    # (features, kernel, stride, padding) per layer.
    layers: Sequence[tuple[int, int, int, str]] = (
        (32, 5, 2, "VALID"),
        (64, 3, 1, "VALID"),
        (64, 3, 1, "SAME"),
    )
    normalization: str = "batch"

    @nn.compact
    def __call__(self, heightmap: jax.Array, train: bool, mask: jax.Array | None) -> jax.Array:
        x = jnp.asarray(heightmap, jnp.float32)
        stats_mask = None if mask is None else mask.reshape((-1, 1, 1, 1))
        for i, (features, kernel, stride, padding) in enumerate(self.layers):
            # No conv bias where a normalisation's shift follows and makes it redundant.
            x = nn.Conv(
                features,
                (kernel, kernel),
                strides=(stride, stride),
                padding=padding,
                use_bias=self.normalization == "none",
                name=f"conv_{i}",
            )(x)
            if self.normalization == "batch":
                x = nn.BatchNorm(
                    use_running_average=not train,
                    momentum=BATCH_NORM_MOMENTUM,
                    name=f"batch_norm_{i}",
                )(x, mask=stats_mask)
            elif self.normalization == "layer":
                x = nn.LayerNorm(name=f"layer_norm_{i}")(x)
            x = nn.relu(x)
            x = nn.max_pool(x, (2, 2), strides=(2, 2))
        return x


class GlobalQNetwork(nn.Module):
    """CNN1 (height map -> 13x13x64), MLP1 (6-d pose and goal -> 16), concat
    10816 + 16 = 10832 features, MLP2 (3 dense layers -> 16 Q-values).

    BatchNorm: with ``train=True`` each BatchNorm normalises with the statistics
    of the batch (of the items where ``mask`` is true, when given) and the caller
    must make ``batch_stats`` mutable to receive the updated running averages;
    with ``train=False`` (acting, bootstrapping) it uses the running averages.
    ``apply_q`` handles this for both networks.
    """

    mlp1_sizes: Sequence[int] = (64, 16)
    mlp2_hidden_sizes: Sequence[int] = (256, 64)
    num_actions: int = NUM_ACTIONS
    normalization: str = "batch"

    @nn.compact
    def __call__(self, obs: dict, train: bool = False, mask: jax.Array | None = None) -> jax.Array:
        image_features = HeightMapEncoder(normalization=self.normalization, name="cnn1")(obs["heightmap"], train, mask)
        image_features = image_features.reshape((image_features.shape[0], -1))

        # The yaw encoding of the low-level network applies here for the same reason.
        pose_goal = encode_pose_goal(obs["vector"])
        for i, width in enumerate(self.mlp1_sizes):
            pose_goal = nn.Dense(width, name=f"mlp1_{i}")(pose_goal)
            pose_goal = nn.relu(_layer_norm(self.normalization, f"mlp1_norm_{i}", pose_goal))

        x = jnp.concatenate([image_features, pose_goal], axis=-1)
        for i, width in enumerate(self.mlp2_hidden_sizes):
            x = nn.relu(_layer_norm(self.normalization, f"mlp2_norm_{i}", nn.Dense(width, name=f"mlp2_{i}")(x)))
        return nn.Dense(self.num_actions, name="mlp2_q_values")(x)


def allowed_normalizations(agent: str) -> tuple[str, ...]:
    """The normalisations ``agent``'s network can have: the low-level MLP has no BatchNorm."""
    if agent not in AGENTS:
        raise ValueError(f"unknown agent {agent!r}; expected one of {AGENTS}")
    return tuple(n for n in NORMALIZATIONS if agent != "lowlevel" or n != "batch")


def _check(agent: str, normalization: str | None) -> str:
    """``normalization``, or the agent's default for None; ValueError for one it cannot have."""
    allowed = allowed_normalizations(agent)
    normalization = DEFAULT_NORMALIZATION[agent] if normalization is None else normalization
    if normalization not in allowed:
        raise ValueError(f"normalization {normalization!r} of the {agent} network; expected one of {allowed}")
    return normalization


def make_network(agent: str, normalization: str | None = None) -> nn.Module:
    """The Q-network of ``agent`` ("lowlevel" or "global") with ``normalization`` (one of
    :data:`NORMALIZATIONS`; the agent's default for None)."""
    normalization = _check(agent, normalization)
    if agent == "lowlevel":
        return LowLevelQNetwork(normalization=normalization)
    return GlobalQNetwork(normalization=normalization)


def normalization_of(variables: dict) -> str:
    """The normalisation of the network ``variables`` belong to: "batch" where they hold BatchNorm
    statistics, "layer" where their parameters hold LayerNorm layers, else "none"."""
    if "batch_stats" in variables:
        return "batch"
    params = variables.get("params", {})
    names = [jax.tree_util.keystr(path) for path, _ in jax.tree_util.tree_flatten_with_path(params)[0]]
    return "layer" if any("norm" in name for name in names) else "none"


def example_observation(agent: str, batch_size: int = 1):
    """A zero observation pytree of ``agent`` with a leading batch axis."""
    vector = jnp.zeros((batch_size, POSE_GOAL_DIM), jnp.float32)
    if agent == "lowlevel":
        return vector
    if agent == "global":
        return {"heightmap": jnp.zeros((batch_size, *HEIGHTMAP_SHAPE), jnp.float32), "vector": vector}
    raise ValueError(f"unknown agent {agent!r}; expected one of {AGENTS}")


def init_network(agent: str, key: jax.Array, normalization: str | None = None) -> dict:
    """Fresh variables of ``agent``'s network: {"params"}, with "batch_stats" under BatchNorm."""
    return make_network(agent, normalization).init(key, example_observation(agent))


def apply_q(network: nn.Module, variables: dict, obs, train: bool = False, mask: jax.Array | None = None):
    """Q-values [B, 16] and the new batch_stats (None for a network without BatchNorm).

    ``train=True`` normalises with batch statistics (restricted to the items
    where the boolean ``mask`` [B] is true, when given) and returns the updated
    running averages; ``train=False`` uses the running averages and returns them
    unchanged.
    """
    if "batch_stats" not in variables:
        return network.apply(variables, obs), None
    if train:
        q, updates = network.apply(variables, obs, train=True, mask=mask, mutable=["batch_stats"])
        return q, updates["batch_stats"]
    return network.apply(variables, obs, train=False), variables["batch_stats"]
