"""Real robot models (dm-control, gymnasium-robotics, metaworld, myosuite) and feature scenes
for developing and benchmarking the guard on models it was never tuned on (issue 9)."""

from bench.robots.corpus import CORPUS, CorpusEnv, ModelSpec, coverage, make_env, spec

__all__ = ["CORPUS", "CorpusEnv", "ModelSpec", "coverage", "make_env", "spec"]
