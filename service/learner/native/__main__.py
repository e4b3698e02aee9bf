"""`python -m service.learner.native`: build SAC's and TD3's native update into the cache
(e.g. in a container image)."""

from service.learner.native import built_path, load

found = load()
print(found if isinstance(found, str) else f"native learner update: {built_path()}")
raise SystemExit(1 if isinstance(found, str) else 0)
