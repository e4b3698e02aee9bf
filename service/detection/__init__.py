"""Deferred detection: the detectors in their own process, behind the step loop."""
