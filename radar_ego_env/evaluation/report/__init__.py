"""Figures and tables of evaluation runs."""
