"""Scoring and presenting runs: the paper's metrics and tables, statistics, figures."""
