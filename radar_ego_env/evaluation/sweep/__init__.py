"""Sweeps: closed-loop evaluations over a grid of radar, fault and estimator settings."""
