"""shovel-soil: a Gymnasium environment of a human-like weeding shovel in bonded soil.

``gym.make("ShovelSoil-v0")`` (after ``import shovel_env``) or
``gym.make("shovel_env:ShovelSoil-v0")`` builds :class:`shovel_env.env.ShovelSoilEnv`.
"""

import gymnasium

__version__ = "0.1.0"

#: 600 control steps of 0.1 s: a 3.5 m bin at the slowest speed (0.1 m/s) takes 430
#: (425 of travel and the drive's start from rest).
MAX_EPISODE_STEPS = 600

if "ShovelSoil-v0" not in gymnasium.registry:
    gymnasium.register(
        id="ShovelSoil-v0",
        entry_point="shovel_env.env:ShovelSoilEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
