"""Violation capsules in the service: kept from a run's guard (keep), re-simulated and
verified (replay), the `simguard capsule` command (cli), rendered (render: optional)."""
