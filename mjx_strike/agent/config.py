"""Settings of a training run: :class:`TrainConfig` (holding the environment's ``EnvConfig`` and
the learner's ``DQNConfig``) and the defaults of each agent. Its flagged fields, and those of the
configs it holds, are ``train.py``'s flags (``mjx_strike.flags``)."""

from __future__ import annotations

import dataclasses
import math

from mjx_strike import flags, serialization
from mjx_strike.agent import dqn, networks, pqn
from mjx_strike.core.tasks import GLOBAL, LOWLEVEL
from mjx_strike.envs.config import EnvConfig

# Strike budgets of the paper's training runs, drawn on learning curves for comparison.
PAPER_BUDGET_STRIKES = {LOWLEVEL: 5350, GLOBAL: 183_000}

# Evaluation metrics that can pick the shipped snapshot (the best value over the chunks wins).
SELECT_METRICS = ("eval_success", "eval_collision_free_success")

# Learning algorithms: the paper's double DQN with a replay buffer, and PQN (``agent.pqn``).
DQN, PQN = "dqn", "pqn"
ALGORITHMS = (DQN, PQN)

# Matrix-product precisions a config may ask for the networks (``jax.default_matmul_precision``).
MATMUL_PRECISIONS = ("default", "bfloat16", "tensorfloat32", "float32", "highest")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run. Strike counts add up over all training environments.

    ``dqn.epsilon_decay_steps`` counts training strikes. ``iterations_per_chunk`` times
    ``strikes_per_iteration`` must cover ``env.max_strikes``, so that every evaluation episode
    ends inside the chunk that evaluates it. ``algorithm`` "dqn" learns from the replay buffer
    (``gradient_steps`` batches of ``dqn.batch_size`` per iteration, after ``learning_starts``);
    "pqn" learns from each iteration's strikes alone (``pqn``'s epochs and minibatches), with
    LayerNorm networks, and has no buffer. The environments observe no height map
    (``env.render_heightmap`` False): the replay buffer stores what maps are drawn from, and the
    maps are rendered where a network reads them. The networks may use faster matrix products
    than the physics, which needs full float32 (TF32 contact solves go wrong on GPUs).
    """

    algorithm: str = flags.option(
        DQN, "learning algorithm: the paper's double DQN with a replay buffer, or PQN, Q-learning from the "
        "lambda-returns of each iteration's strikes without replay or target network (with its own defaults of "
        "--strikes-per-iteration and --chunk-iterations; docs/training.md)", choices=ALGORITHMS,
    )
    num_envs: int = flags.option(2048, "training environments stepped in one batch", check=flags.positive_integer)
    total_strikes: int = flags.option(200_000, "training strikes over all environments, rounded up to whole chunks",
                                      check=flags.positive_integer)
    gradient_steps: int = flags.option(64, "DQN's gradient steps after each iteration", check=flags.positive_integer)
    strikes_per_iteration: int = flags.option(1, "strikes of every environment between updates",
                                              check=flags.positive_integer)
    iterations_per_chunk: int = flags.option(15, "iterations per jitted chunk (one evaluation each)",
                                             flag="chunk-iterations", check=flags.positive_integer)
    buffer_size: int = flags.option(200_000, "DQN's replay buffer capacity in transitions",
                                    check=flags.positive_integer)
    learning_starts: int = flags.option(4096, "training strikes before DQN's first update",
                                        check=flags.non_negative_integer)
    eval_episodes: int = flags.option(256, "fixed evaluation episodes", check=flags.positive_integer)
    eval_seed: int = 20_240_917
    select_metric: str = flags.option("eval_success", "evaluation metric whose best chunk the policy file keeps",
                                      choices=SELECT_METRICS)
    network_matmul_precision: str = flags.option(
        "tensorfloat32", "matrix-product precision of the networks; the physics always runs at 'highest'",
        choices=MATMUL_PRECISIONS,
    )
    # Devices the environments, the replay buffer and every batch are split over.
    devices: int = flags.option(1, "devices", check=flags.positive_integer, cli=False)
    env: EnvConfig = flags.nested(EnvConfig(render_heightmap=False))
    dqn: dqn.DQNConfig = flags.nested(dqn.DQNConfig())
    pqn: pqn.PQNConfig = flags.nested(pqn.PQNConfig(), prefix="pqn-")

    @property
    def agent(self) -> str:
        """The agent trained: the environment's task."""
        return self.env.task

    @property
    def network_normalization(self) -> str:
        """How the network's hidden layers are normalised: PQN's networks use LayerNorm."""
        return "layer" if self.algorithm == PQN else networks.DEFAULT_NORMALIZATION[self.agent]

    @property
    def updates_per_iteration(self) -> int:
        return self.gradient_steps if self.algorithm == DQN else self.pqn.epochs * self.pqn.minibatches

    @property
    def samples_per_update(self) -> int:
        """Transitions in the batch of one gradient step."""
        if self.algorithm == DQN:
            return self.dqn.batch_size
        return self.num_envs * self.strikes_per_iteration // self.pqn.minibatches

    @property
    def strikes_per_chunk(self) -> int:
        return self.num_envs * self.strikes_per_iteration * self.iterations_per_chunk

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.total_strikes / self.strikes_per_chunk)

    def validate(self) -> None:
        """Raise ValueError naming the first impossible setting."""
        flags.check(self)
        if self.env.render_heightmap:
            raise ValueError("TrainConfig.env.render_heightmap must be False: training renders the maps it reads")
        inserted = self.num_envs * self.strikes_per_iteration
        if self.algorithm == PQN and (inserted // self.devices) % self.pqn.minibatches:
            raise ValueError(
                f"the {inserted // self.devices} strikes of an iteration on each device (num_envs x "
                f"strikes_per_iteration / devices) do not split into {self.pqn.minibatches} equal PQN minibatches"
            )
        if self.algorithm == DQN and self.buffer_size < inserted:
            raise ValueError(
                f"buffer_size {self.buffer_size} is smaller than the {inserted} transitions one "
                "iteration inserts (num_envs x strikes_per_iteration)"
            )
        if self.algorithm == DQN and self.learning_starts > self.buffer_size:
            raise ValueError(
                f"learning_starts {self.learning_starts} exceeds buffer_size {self.buffer_size}: "
                "learning would never start"
            )
        if self.iterations_per_chunk * self.strikes_per_iteration < self.env.max_strikes:
            raise ValueError(
                f"a chunk of {self.iterations_per_chunk} iterations x {self.strikes_per_iteration} "
                f"strikes is shorter than max_strikes {self.env.max_strikes}: its evaluation episodes "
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
        self.env.validate()
        from mjx_strike.sim.mjx_backend import check_impl

        check_impl(self.env.impl)

    def to_dict(self) -> dict:
        return serialization.to_json(self)

    @classmethod
    def from_dict(cls, values: dict) -> TrainConfig:
        """The config of ``to_dict``'s form, or of the flat form written before 0.2.0
        (:func:`upgrade_flat_config`); DecodeError naming a field that does not fit."""
        if "env" not in values:
            values = upgrade_flat_config(values)
        return serialization.from_json(cls, values)


# The fields of the flat config written before 0.2.0 that are EnvConfig's now, by their new names.
_FLAT_ENV_FIELDS = {
    "agent": "task", "max_strikes": "max_strikes", "collision_penalty": "collision_penalty_scale",
    "obstacle_moved_penalty": "obstacle_moved_penalty", "obstacle_moved_threshold": "obstacle_moved_threshold",
    "out_of_bounds_penalty": "out_of_bounds_penalty", "blocked_fraction": "blocked_fraction",
    "start_margin": "start_margin", "impl": "impl", "warp_graph_mode": "warp_graph_mode", "robot": "robot",
    "integrator": "integrator",
}


def upgrade_flat_config(values: dict) -> dict:
    """A training config of the flat form written before 0.2.0 (the environment's settings beside
    the run's) in ``TrainConfig.to_dict``'s form, the environment's other settings at their
    defaults (the flat form left them there)."""
    values = dict(values)
    env = serialization.to_json(EnvConfig(render_heightmap=False))
    for old, new in _FLAT_ENV_FIELDS.items():
        if old in values:
            env[new] = values.pop(old)
    return {**values, "env": env}


def default_config(agent: str, algorithm: str = DQN) -> TrainConfig:
    """The defaults of the training command for ``agent`` learning by ``algorithm``.

    The paper gives the discount (0.9), tau (0.005) and the global agent's budget (183,000
    strikes); the rest was chosen for 2048 environments on one GPU, where the gradient steps per
    iteration trade learning per strike against strikes per second. The global agent trains on
    evaluation-like layouts (90 % with the straight path blocked) at 1000 per metre of obstacle
    displacement (a 10 cm shove then costs the +100 goal reward) and keeps the snapshot of best
    collision-free success. PQN strikes 8 times per iteration (its λ-returns reach that far), so
    2 iterations per chunk cover an evaluation episode.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; expected one of {ALGORITHMS}")
    config = _dqn_default(agent)
    if algorithm == PQN:
        config = dataclasses.replace(config, algorithm=PQN, strikes_per_iteration=8, iterations_per_chunk=2)
    return config


def _dqn_default(agent: str) -> TrainConfig:
    if agent == LOWLEVEL:
        return TrainConfig(
            total_strikes=300_000,
            gradient_steps=64,
            dqn=dqn.DQNConfig(epsilon_decay_steps=40_000),
        )
    if agent == GLOBAL:
        return TrainConfig(
            total_strikes=900_000,
            gradient_steps=16,
            select_metric="eval_collision_free_success",
            env=EnvConfig(task=GLOBAL, render_heightmap=False, collision_penalty_scale=1000.0, blocked_fraction=0.9),
            dqn=dqn.DQNConfig(epsilon_decay_steps=90_000),
        )
    raise ValueError(f"unknown agent {agent!r}; expected one of {networks.AGENTS}")
