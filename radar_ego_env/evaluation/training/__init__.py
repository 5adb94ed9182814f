"""Training stable-baselines3 agents on the radar envs (the `train` extra)."""
