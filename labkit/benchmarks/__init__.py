"""Benchmarks printed by ``python -m labkit bench`` (one module per area)."""
