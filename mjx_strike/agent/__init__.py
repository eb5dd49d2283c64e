"""The learning agent: Q-networks, double DQN, the replay buffer, training settings, the pure training
functions and their sharding, the host training driver, checkpoints and the training log."""
