"""Learning: MAUP (MADDPG), DDPG and Random baselines, Tiny MAUP sizing, pruning, export."""
