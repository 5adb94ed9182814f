"""Replay of recorded radar data through the estimator (`radar-ego replay`)."""
