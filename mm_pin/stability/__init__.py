"""Linearised closed-loop stability analysis on python-control."""
