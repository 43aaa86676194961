"""The Gymnasium ids of usvnav's environments, registered by ``import usvnav`` (entry points by name: nothing of
the environments is imported until ``gymnasium.make`` builds one)."""

from __future__ import annotations

SINGLE_ID = "usvnav/SingleUSV-v0"
FORMATION_ID = "usvnav/FormationUSV-v0"
GENERALIST_ID = "usvnav/Generalist-v0"
ENTRY_POINTS = {
    SINGLE_ID: ("usvnav.envs.gym:SingleUSVEnv", "usvnav.envs.gym:SingleUSVVectorEnv"),
    FORMATION_ID: ("usvnav.envs.gym:FormationUSVEnv", "usvnav.envs.gym:FormationUSVVectorEnv"),
    GENERALIST_ID: ("usvnav.envs.gym:GeneralistEnv", "usvnav.envs.gym:GeneralistVectorEnv"),
}
"""Gymnasium id -> (the env's entry point, its native vector env's)."""


def register_envs() -> None:
    """Register the usvnav environments with Gymnasium (idempotent)."""
    import gymnasium as gym

    for env_id, (entry, vector_entry) in ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry, vector_entry_point=vector_entry)
