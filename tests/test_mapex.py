"""The prediction-guided explorers (MapEx, PIPE: sea_torchrl.planning.mapex, .pipe) on hand-made local maps,
and their evaluate settings."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from sea_torchrl.camera import Camera
from sea_torchrl.categories import FLOOR, WALL
from sea_torchrl.config import CompletionConfig
from sea_torchrl.evaluate import EvaluateConfig, PredictionConfig, make_policy, method_name
from sea_torchrl.planning.mapex import MapExExplorer, candidate_cells, gain_maps
from sea_torchrl.planning.pipe import PipeExplorer, path_views, pipe_gains

M, RES = 128, 0.0375  # the local map of the paper: 4.8 m
AGENT = (64, 64)


def doorway_scene(room_conf: float, west_conf: float) -> TensorDict:
    """A seen corridor 1.2 m wide (rows 48-80, walls at rows 47 and 81) from the agent at (64, 64): west to a
    frontier at column 24 (40 cells, 1.5 m), where it opens onto unseen space predicted as a room (columns
    0-23); east to a seen wall at column 104 with a doorway (rows 52-76, the frontier 39 cells away) behind
    which an unseen room (columns 105-127) is predicted. Everything else is predicted wall. Confidences:
    ``room_conf`` in the east room, ``west_conf`` in the west one."""
    explored = torch.zeros(M, M, dtype=torch.bool)
    obstacle = torch.zeros(M, M, dtype=torch.bool)
    explored[47:82, 24:105] = True
    obstacle[47, 24:105] = obstacle[81, 24:105] = True
    obstacle[47:82, 104] = True
    obstacle[52:77, 104] = False  # the doorway
    labels = torch.full((M, M), WALL, dtype=torch.uint8)
    labels[48:81, 24:104] = FLOOR  # the corridor
    labels[52:77, 104] = FLOOR  # the doorway
    labels[:, 105:] = FLOOR  # the east room
    labels[:, :24] = FLOOR  # the west room
    labels[obstacle] = WALL
    m_conf = torch.ones(M, M)
    m_conf[:, 105:] = room_conf
    m_conf[:, :24] = west_conf
    m_conf[explored] = 1.0
    return TensorDict(m_explored=explored[None], m_obstacle=obstacle[None], m_cmplt=labels[None],
                      m_conf=m_conf[None], agent_local_cell=torch.tensor([AGENT]), batch_size=[1])


def goal_column(explorer, td: TensorDict) -> float:
    return float(explorer(td.clone())["goal"][0, 0])  # goal x in [-1, 1]: columns, east positive


@pytest.mark.parametrize("kind", [MapExExplorer, PipeExplorer])
@pytest.mark.parametrize("gain", ["coverage", "semantic"])
def test_an_uncertain_room_behind_a_doorway_beats_a_seen_corridor_at_the_same_distance(kind, gain):
    explorer = kind(RES, gain=gain, min_distance=0.0)
    agent_x = (AGENT[1] + 0.5) * 2 / M - 1
    # East: the doorway, or a corridor cell that looks into the room through it (4+ cells off the agent).
    assert goal_column(explorer, doorway_scene(room_conf=0.3, west_conf=0.95)) > agent_x + 0.06
    # The uncertainty decides: the same map with the doubt in the west room goes west.
    assert goal_column(explorer, doorway_scene(room_conf=1.0, west_conf=0.3)) < agent_x - 0.06


def test_the_room_is_seen_only_through_the_doorway():
    """Closing the doorway in the prediction hides the room from the corridor: its candidates on the seen
    side lose their gain."""
    td = doorway_scene(room_conf=0.3, west_conf=0.95)
    settings = dict(resolution=RES, camera=Camera(), kind="coverage", uncertainty_weight=1.0,
                    semantic_weight=1.0, factor=4, dilation=5, backend="torch")
    gains = []
    for close in (False, True):
        labels = td["m_cmplt"].clone()
        if close:
            labels[0, 52:77, 104] = WALL
        maps = gain_maps(td["m_explored"], td["m_obstacle"], td["agent_local_cell"], labels=labels,
                         m_conf=td["m_conf"], **settings)
        cand = candidate_cells(td["m_explored"], td["m_obstacle"], maps.occluder_fine, maps.distance, 16)
        endpoint, path = pipe_gains(maps, cand, block=16, factor=4, camera=Camera(), resolution=RES, views=8,
                                    rays_per_view=8)
        door = (cand.cell[0, :, 1] == 104) & cand.valid[0]  # frontier viewpoints at the doorway
        gains.append((endpoint, path, door))
    (open_end, open_path, door), (shut_end, _, _) = gains
    assert door.any() and (open_end[0, door] > 0.5).all()  # m^2 of doubt seen through the doorway
    assert (shut_end[0, door] < 0.05 * open_end[0, door]).all()


def test_pathwise_gain_is_at_least_the_endpoints():
    td = doorway_scene(room_conf=0.3, west_conf=0.5)
    maps = gain_maps(td["m_explored"], td["m_obstacle"], td["agent_local_cell"], resolution=RES,
                     camera=Camera(), labels=td["m_cmplt"], m_conf=td["m_conf"], kind="coverage",
                     uncertainty_weight=1.0, semantic_weight=1.0, factor=4, dilation=5, backend="torch")
    cand = candidate_cells(td["m_explored"], td["m_obstacle"], maps.occluder_fine, maps.distance, 16)
    endpoint, path = pipe_gains(maps, cand, block=16, factor=4, camera=Camera(), resolution=RES, views=8,
                                rays_per_view=8)
    assert (path >= endpoint - 1e-5).all() and (path > endpoint + 1e-3).any()
    assert (path[~cand.valid] == 0).all()


def test_path_views_follow_the_descent_and_mark_each_view_once():
    # An L-shaped field: down column 0 from the agent at (0, 0), then east along row 5.
    distance = torch.full((1, 6, 6), float("inf"))
    distance[0, :, 0] = torch.arange(6.0)
    distance[0, 5, :] = 5.0 + torch.arange(6.0)
    incidence = path_views(distance, torch.tensor([[[5, 5]]]), torch.tensor([[True]]), block=3, views=4)
    blocks = incidence.view(4, 4)  # (block, heading); headings 0 east, 1 north (+row), 2 west, 3 south
    # East along row 5 (blocks 3, 2), then north up column 0 (blocks 2, 0); the agent's cell is no view.
    assert set(map(tuple, blocks.nonzero().tolist())) == {(3, 0), (2, 0), (2, 1), (0, 1)}


def test_explorers_are_repeatable_and_fall_back_without_completion():
    td = doorway_scene(room_conf=0.3, west_conf=0.95)
    for kind in (MapExExplorer, PipeExplorer):
        explorer = kind(RES, min_distance=0.0)
        assert torch.equal(explorer(td.clone())["goal"], explorer(td.clone())["goal"])
        plain = explorer(td.exclude("m_cmplt", "m_conf"))["goal"]  # unknown area, seen walls occluding
        assert plain.shape == (1, 2) and bool((plain.abs() <= 1).all())
    with pytest.raises(ValueError, match="gain must be one of"):
        MapExExplorer(RES, gain="area")
    with pytest.raises(ValueError, match="rays_per_view must be even"):
        PipeExplorer(RES, rays_per_view=3)


def test_evaluate_settings_and_names():
    cfg = EvaluateConfig(policy="pipe", gain="semantic", completion=CompletionConfig(enabled=True))
    assert method_name(cfg) == "pipe_semantic" and method_name(EvaluateConfig(policy="mapex")) == "mapex"
    policy = make_policy(cfg, 0.0375)
    assert isinstance(policy, PipeExplorer) and policy.gain == "semantic"
    assert policy.camera == cfg.env.camera
    with pytest.raises(ValueError, match="gain must be coverage or semantic"):
        EvaluateConfig(policy="mapex", gain="area")
    with pytest.raises(ValueError, match="uncertainty_weight must lie in"):
        PredictionConfig(uncertainty_weight=2.0)
