"""Where runs train. The daemon (service/daemon/core.py) talks to its runs' workers only
through an Executor (base.py): local processes, one spawned worker per run over a pipe
(local.py, the default), or a Ray cluster, one actor per run (ray.py, ray_actor.py; the
`cluster` extra). factory.py picks one from the settings."""
