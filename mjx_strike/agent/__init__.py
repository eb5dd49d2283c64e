"""The learning agent: Q-networks, double DQN, the replay buffer, the jitted trainer, checkpoints and
the training log."""
