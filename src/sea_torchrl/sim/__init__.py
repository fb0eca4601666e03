"""The simulator: procedural 2.5-D houses, a batched ray caster, a segmentation-noise model, agent motion,
and the TorchRL env over them (with gymnasium faces). ``docs/simulator.md`` is the guide::

    from sea_torchrl.sim import IndoorExplorationEnv, load_split

    env = IndoorExplorationEnv(load_split("train", 4), num_envs=16, seed=0)
    td = env.rollout(100)

Each piece also works on its own tensors: :class:`RayCaster` renders any :class:`SceneTensors`,
:func:`corrupt_observation` corrupts any labels, :func:`step_agents` moves agents on any navigable grid.
The gym faces are imported on first use (their module reads the run config, which imports this package).
"""

from sea_torchrl.sim.actions import MOVE_FORWARD, NUM_ACTIONS, TURN_LEFT, TURN_RIGHT
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.house_spec import GENERATOR_VERSION, HouseSpec
from sea_torchrl.sim.motion import NavigableSampler, is_navigable, step_agents, wrap_angle
from sea_torchrl.sim.render import RayCaster, pack_height_code
from sea_torchrl.sim.scene import Room, Scene, SceneTensors, navigable_mask
from sea_torchrl.sim.scene_io import FORMAT_VERSION, load_scene, save_scene
from sea_torchrl.sim.scenes import SCENE_ORDERS, SPLIT_SEEDS, generate_house, load_split, split_scene
from sea_torchrl.sim.segmentation import SIMILAR_CLASS_GROUPS, SegmentationNoise, corrupt_observation

_GYM_FACES = ("IndoorExplorationGym", "IndoorExplorationVectorGym")


def __getattr__(name: str):
    if name in _GYM_FACES:
        from sea_torchrl.sim import gym  # noqa: PLC0415 - gym imports the config, which imports this package

        return getattr(gym, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "FORMAT_VERSION",
    "GENERATOR_VERSION",
    "MOVE_FORWARD",
    "NUM_ACTIONS",
    "SCENE_ORDERS",
    "SIMILAR_CLASS_GROUPS",
    "SPLIT_SEEDS",
    "TURN_LEFT",
    "TURN_RIGHT",
    "HouseSpec",
    "IndoorExplorationEnv",
    "IndoorExplorationGym",
    "IndoorExplorationVectorGym",
    "NavigableSampler",
    "RayCaster",
    "Room",
    "Scene",
    "SceneTensors",
    "SegmentationNoise",
    "corrupt_observation",
    "generate_house",
    "is_navigable",
    "load_scene",
    "load_split",
    "navigable_mask",
    "pack_height_code",
    "save_scene",
    "split_scene",
    "step_agents",
    "wrap_angle",
]
