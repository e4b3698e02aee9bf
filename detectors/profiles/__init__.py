"""Calibrated threshold profiles shipped for known models (one JSON file per env id)."""
