"""Settings of a training run: :class:`TrainConfig`, the defaults of each agent, and the table of
command-line flags that set them."""

from __future__ import annotations

import dataclasses
import math

from mjx_strike.agent import dqn, networks
from mjx_strike.envs.strike_env import EnvConfig
from mjx_strike.sim.mjx_backend import check_impl

# Strike budgets of the paper's training runs, drawn on learning curves for comparison.
PAPER_BUDGET_STRIKES = {"lowlevel": 5350, "global": 183_000}

# Evaluation metrics that can pick the shipped snapshot (the best value over the chunks wins).
SELECT_METRICS = ("eval_success", "eval_collision_free_success")

# Matrix-product precisions a config may ask for the networks (``jax.default_matmul_precision``).
MATMUL_PRECISIONS = ("default", "bfloat16", "tensorfloat32", "float32", "highest")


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
    # The global agent's penalty per metre of summed obstacle displacement in a strike, and its
    # fixed penalty for each obstacle a strike moves further than obstacle_moved_threshold.
    collision_penalty: float = EnvConfig.collision_penalty_scale
    obstacle_moved_penalty: float = EnvConfig.obstacle_moved_penalty
    obstacle_moved_threshold: float = EnvConfig.obstacle_moved_threshold
    # Reward lost by a strike that puts the target off the table (EnvConfig).
    out_of_bounds_penalty: float = EnvConfig.out_of_bounds_penalty
    # The global agent's fraction of layouts with the straight path blocked (EnvConfig).
    blocked_fraction: float = EnvConfig.blocked_fraction
    # How far inside the table edge targets start (EnvConfig).
    start_margin: float = EnvConfig.start_margin
    # The evaluation metric whose best value picks the policy file's snapshot (SELECT_METRICS).
    select_metric: str = "eval_success"
    # The networks may use faster matrix products than the physics, which needs full float32
    # (TF32 contact solves go wrong on GPUs): TF32 on GPUs, no difference on CPUs.
    network_matmul_precision: str = "tensorfloat32"
    # Devices the environments, the replay buffer and every batch are split over.
    devices: int = 1
    # MJX's physics implementation (EnvConfig.impl).
    impl: str = EnvConfig.impl
    # How a GPU runs MuJoCo Warp's step as a CUDA graph (EnvConfig.warp_graph_mode).
    warp_graph_mode: str = EnvConfig.warp_graph_mode
    # What strikes in the training environments (EnvConfig.robot).
    robot: str = EnvConfig.robot
    # The physics integrator of the training environments (EnvConfig.integrator).
    integrator: str = EnvConfig.integrator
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
            obstacle_moved_penalty=self.obstacle_moved_penalty,
            obstacle_moved_threshold=self.obstacle_moved_threshold,
            out_of_bounds_penalty=self.out_of_bounds_penalty,
            blocked_fraction=self.blocked_fraction,
            start_margin=self.start_margin,
            render_heightmap=False,
            impl=self.impl,
            warp_graph_mode=self.warp_graph_mode,
            robot=self.robot,
            integrator=self.integrator,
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
        for name in ("collision_penalty", "obstacle_moved_penalty", "out_of_bounds_penalty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if self.select_metric not in SELECT_METRICS:
            raise ValueError(f"select_metric must be one of {SELECT_METRICS}, got {self.select_metric!r}")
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
        check_impl(self.impl)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> TrainConfig:
        values = dict(values)
        values["dqn"] = dqn.DQNConfig(**values["dqn"])
        return cls(**values)


def default_config(agent: str) -> TrainConfig:
    """The defaults of the training command for ``agent``.

    The paper gives the discount (0.9), tau (0.005) and the global agent's budget (183,000
    strikes); the rest was chosen for 2048 environments on one GPU, where the gradient steps per
    iteration trade learning per strike against strikes per second. The global agent trains on
    evaluation-like layouts (90 % with the straight path blocked) at 1000 per metre of obstacle
    displacement (a 10 cm shove then costs the +100 goal reward) for 900,000 strikes:
    at the earlier 100 per metre on uniform layouts, shoving the obstacles aside paid, and the
    shipped agent's snapshot came after 491,520 strikes (README, Results).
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
            total_strikes=900_000,
            gradient_steps=16,
            collision_penalty=1000.0,
            blocked_fraction=0.9,
            select_metric="eval_collision_free_success",
            dqn=dqn.DQNConfig(epsilon_decay_steps=90_000),
        )
    raise ValueError(f"unknown agent {agent!r}; expected one of {networks.AGENTS}")


# (flag, TrainConfig field or "dqn.<DQNConfig field>", type, help)
SETTINGS = (
    ("--num-envs", "num_envs", int, "training environments stepped in one batch"),
    ("--total-strikes", "total_strikes", int, "training strikes over all environments, rounded up to whole chunks"),
    ("--gradient-steps", "gradient_steps", int, "gradient steps after each iteration"),
    ("--strikes-per-iteration", "strikes_per_iteration", int, "strikes of every environment between updates"),
    ("--chunk-iterations", "iterations_per_chunk", int, "iterations per jitted chunk (one evaluation each)"),
    ("--buffer-size", "buffer_size", int, "replay buffer capacity in transitions"),
    ("--learning-starts", "learning_starts", int, "training strikes before the first update"),
    ("--eval-episodes", "eval_episodes", int, "fixed evaluation episodes"),
    ("--max-strikes", "max_strikes", int, "strike limit of an episode"),
    (
        "--collision-penalty",
        "collision_penalty",
        float,
        "global agent: reward lost per metre the obstacles move in a strike",
    ),
    (
        "--obstacle-moved-penalty",
        "obstacle_moved_penalty",
        float,
        "global agent: reward lost for each obstacle a strike moves further than --obstacle-moved-threshold",
    ),
    ("--obstacle-moved-threshold", "obstacle_moved_threshold", float, "metres; see --obstacle-moved-penalty"),
    (
        "--out-of-bounds-penalty",
        "out_of_bounds_penalty",
        float,
        "reward lost by a strike that puts the target off the table (the paper's 100)",
    ),
    (
        "--blocked-fraction",
        "blocked_fraction",
        float,
        "global agent: fraction of training layouts whose first obstacle blocks the straight path to the goal",
    ),
    (
        "--start-margin",
        "start_margin",
        float,
        "metres inside the table edge within which no episode's target starts (its bounding circle)",
    ),
    (
        "--select-metric",
        "select_metric",
        str,
        f"evaluation metric whose best chunk the policy file keeps: one of {', '.join(SELECT_METRICS)}",
    ),
    ("--learning-rate", "dqn.learning_rate", float, "Adam learning rate"),
    ("--discount", "dqn.discount", float, "discount factor; the paper used 0.9 and mentions 0"),
    ("--tau", "dqn.tau", float, "soft target update rate, the paper's"),
    ("--batch-size", "dqn.batch_size", int, "transitions per gradient step"),
    ("--huber-delta", "dqn.huber_delta", float, "Huber loss threshold"),
    ("--max-grad-norm", "dqn.max_grad_norm", float, "global gradient-norm clip"),
    ("--epsilon-start", "dqn.epsilon_start", float, "exploration rate at the start"),
    ("--epsilon-end", "dqn.epsilon_end", float, "exploration rate after the decay"),
    ("--epsilon-decay-strikes", "dqn.epsilon_decay_steps", int, "training strikes of the linear epsilon decay"),
    ("--impl", "impl", str, "MJX physics implementation: 'jax' (any device) or 'warp' (MuJoCo Warp, optional)"),
    (
        "--warp-graph-mode",
        "warp_graph_mode",
        str,
        "with --impl warp on a GPU, how its step runs as a CUDA graph: 'staged', 'staged_ex' or 'warp'",
    ),
    (
        "--robot",
        "robot",
        str,
        "what strikes in training: 'tip' (a light sphere on slide servos) or 'arm' (the whole UR5, "
        "as evaluation simulates it)",
    ),
    (
        "--integrator",
        "integrator",
        str,
        "physics integrator: 'implicitfast' (the twin's) or 'euler' (MJX-JAX and MuJoCo Warp step alike; "
        "keeps Warp's landings finite)",
    ),
    (
        "--network-matmul-precision",
        "network_matmul_precision",
        str,
        "matrix-product precision of the networks; the physics always runs at 'highest'",
    ),
)


def setting(config: TrainConfig, field: str):
    """The value of ``field`` (a TrainConfig field or ``"dqn.<DQNConfig field>"``) in ``config``."""
    if field.startswith("dqn."):
        return getattr(config.dqn, field[4:])
    return getattr(config, field)


def with_settings(base: TrainConfig, values: dict) -> TrainConfig:
    """``base`` with the settings of ``values`` ({field as SETTINGS names it: value}) replaced."""
    top = {field: value for field, value in values.items() if not field.startswith("dqn.")}
    learner = {field[4:]: value for field, value in values.items() if field.startswith("dqn.")}
    return dataclasses.replace(base, **top, dqn=dataclasses.replace(base.dqn, **learner))
