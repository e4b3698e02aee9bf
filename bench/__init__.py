"""Benchmarks that print JSON and tables (run as scripts: python bench/<name>.py)."""
