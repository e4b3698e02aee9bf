"""Rebuild the shipped profiles: `python -m detectors.profiles.build [--steps N]`."""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym

from detectors.calibrate import calibrate
from detectors.profile import profile_file_name

KNOWN_ENVS = (
    "Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5", "Humanoid-v5",
    "HumanoidStandup-v5", "InvertedPendulum-v5", "InvertedDoublePendulum-v5", "Swimmer-v5",
    "Reacher-v5", "Pusher-v5",
)
# The project's own scenes are glitch-prone under random actions by design (ThinWall-v0 is
# built to be tunnelled), so clean running cannot calibrate them: they use model defaults.
OWN_SCENES: tuple[str, ...] = ()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("envs", nargs="*", default=[*KNOWN_ENVS, *OWN_SCENES])
    args = parser.parse_args()
    if any(env_id in OWN_SCENES for env_id in args.envs):
        import scenes  # the project's own scenes live outside this library

        scenes.register_envs()
    here = Path(__file__).parent
    for env_id in args.envs:
        profile = calibrate(gym.make(env_id), args.steps, seed=args.seed)
        path = profile.save(here / profile_file_name(env_id))
        cal = profile.calibration
        print(f"{env_id:28s} energy_tol={profile.energy_tol_j:8.3f} J "
              f"reset_tol={profile.energy_reset_tol_j:8.3f} J "
              f"pen_scales={profile.penetration_ground_scale:.2f}/"
              f"{profile.penetration_solid_scale:.2f}/{profile.penetration_self_scale:.2f} "
              f"max_r={cal['max_energy_residual_j']:.3f} -> {path.name}")


if __name__ == "__main__":
    main()
