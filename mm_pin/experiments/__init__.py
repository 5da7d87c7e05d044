"""Experiments: the paper's scenarios, run configurations, comparisons, metrics and sweeps."""
