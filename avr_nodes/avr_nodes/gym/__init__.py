"""The active recognition task as a Gymnasium environment (docs/gym.md).

``import avr_nodes.gym`` registers ``avr/ActiveRecognition-v0``::

    import gymnasium
    import avr_nodes.gym  # noqa: F401  (registers the id)
    env = gymnasium.make("avr/ActiveRecognition-v0", scenario="cups")

The environment (:class:`~.env.ActiveRecognitionEnv`) runs the core's episode (``core.episode.EpisodeRun``) on
the scenario's ``views`` environment built by ``avr_nodes.assembly.Pipeline``: model views rendered offscreen,
no arm simulation. Nothing here imports rclpy.
"""
from __future__ import annotations

import gymnasium

from .env import ENV_ID, ActiveRecognitionEnv, ObservationLayout

__all__ = ["ENV_ID", "ActiveRecognitionEnv", "ObservationLayout"]

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="avr_nodes.gym.env:ActiveRecognitionEnv",
                       kwargs={"scenario": "cups"})
