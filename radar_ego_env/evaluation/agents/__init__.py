"""The policies that drive: built-in controllers (lane keeping, the pilot, LQR), SB3
agents, and what each needs from the env."""
