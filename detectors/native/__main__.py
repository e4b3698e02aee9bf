"""`python -m detectors.native`: build the native hot path's cache (e.g. in a container image)."""

from detectors.native import load

found = load()
print(found if isinstance(found, str) else f"native hot path: {found.path}")
raise SystemExit(1 if isinstance(found, str) else 0)
