"""sea_torchrl: SEA (semantic map prediction for active exploration) as a batched TorchRL pipeline."""

import gymnasium as _gym

__version__ = "0.1.0"

#: Gymnasium id of the simulator (single env via ``gymnasium.make``, batched via ``gymnasium.make_vec``).
ENV_ID = "sea_torchrl/IndoorExploration-v0"
#: Gymnasium id of the goal-level pipeline (``make_env``: one step is one goal period, SEA's reward).
GOAL_ENV_ID = "sea_torchrl/SemanticExploration-v0"

if ENV_ID not in _gym.registry:
    # String entry points: registering costs nothing until an env is made.
    _gym.register(
        id=ENV_ID,
        entry_point="sea_torchrl.sim.gym:IndoorExplorationGym",
        vector_entry_point="sea_torchrl.sim.gym:IndoorExplorationVectorGym",
    )
if GOAL_ENV_ID not in _gym.registry:
    _gym.register(
        id=GOAL_ENV_ID,
        entry_point="sea_torchrl.gym_goal:SemanticExplorationGym",
        vector_entry_point="sea_torchrl.gym_goal:SemanticExplorationVectorGym",
    )
