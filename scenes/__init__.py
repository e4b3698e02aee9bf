"""MuJoCo scenes of simguard's own, as gymnasium environments.

Call `register_envs()` (idempotent) before `gymnasium.make("simguard/ThinWall-v0")` or
`gymnasium.make("simguard/GatePush-v0")`; registration is explicit so that importing this
package changes no global registry.
"""

from __future__ import annotations

import gymnasium as gym

THINWALL_ID = "simguard/ThinWall-v0"
GATEPUSH_ID = "simguard/GatePush-v0"


def register_envs() -> None:
    if THINWALL_ID not in gym.registry:
        gym.register(id=THINWALL_ID, entry_point="scenes.thinwall:ThinWallEnv",
                     max_episode_steps=100)
    if GATEPUSH_ID not in gym.registry:
        gym.register(id=GATEPUSH_ID, entry_point="scenes.gatepush:GatePushEnv",
                     max_episode_steps=100)


__all__ = ["GATEPUSH_ID", "THINWALL_ID", "register_envs"]
