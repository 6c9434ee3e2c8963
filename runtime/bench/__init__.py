"""Benchmarks that print JSON (`mimesys bench ...`)."""
