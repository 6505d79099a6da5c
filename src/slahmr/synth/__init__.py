"""Synthetic data: rendered demo sequences with ground truth, and array-level fitting problems."""
