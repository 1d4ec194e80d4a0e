"""Gymnasium environments for tethered-satellite retrieval and an F-15-like fighter with faults.

Importing the package registers the environment ids; the classes are imported only by
``gym.make``.
"""

from gymnasium.envs.registration import register

__all__ = ["ENV_IDS"]

ENV_IDS = (
    "tether_env/RigidTetherRetrieval-v0",
    "tether_env/FlexibleTetherRetrieval-v0",
    "tether_env/F15Fault-v0",
)

register(
    id="tether_env/RigidTetherRetrieval-v0",
    entry_point="tether_env.envs.rigid_tether:RigidTetherRetrievalEnv",
    vector_entry_point="tether_env.envs.rigid_tether:RigidTetherRetrievalVectorEnv",
)
register(
    id="tether_env/FlexibleTetherRetrieval-v0",
    entry_point="tether_env.envs.flexible_tether:FlexibleTetherRetrievalEnv",
)
register(
    id="tether_env/F15Fault-v0",
    entry_point="tether_env.envs.f15_fault:F15FaultEnv",
    vector_entry_point="tether_env.envs.f15_fault_vector:F15FaultVectorEnv",
)
