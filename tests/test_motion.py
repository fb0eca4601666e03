import math

import numpy as np
import torch

from sea_torchrl.sim.motion import (
    MOVE_FORWARD,
    TURN_LEFT,
    TURN_RIGHT,
    NavigableSampler,
    is_navigable,
    step_agents,
    wrap_angle,
)
from sea_torchrl.twins import TWINS
from tests.test_twins import assert_identical
from tests.twin_cases import CASES


def _nav(scene):
    return torch.from_numpy(scene.navigable)[None]


def test_turns_change_only_heading(two_rooms):
    pose = torch.tensor([[0.5, 0.5, 0.0], [0.5, 0.5, 3.0]])
    new, hit = step_agents(
        pose,
        torch.tensor([TURN_LEFT, TURN_RIGHT]),
        _nav(two_rooms),
        torch.tensor([0, 0]),
        0.1,
        forward_step=0.25,
        turn_angle=math.radians(30),
    )
    assert torch.equal(new[:, :2], pose[:, :2]) and not hit.any()
    assert torch.allclose(new[:, 2], wrap_angle(torch.tensor([math.radians(30), 3.0 - math.radians(30)])))


def test_forward_moves_exact_step_in_free_space(two_rooms):
    pose = torch.tensor([[0.6, 0.6, math.pi / 4]])
    new, hit = step_agents(
        pose,
        torch.tensor([MOVE_FORWARD]),
        _nav(two_rooms),
        torch.tensor([0]),
        0.1,
        forward_step=0.25,
        turn_angle=0.5,
    )
    assert not hit.any()
    assert torch.allclose(new[0, :2], pose[0, :2] + 0.25 * torch.tensor([math.cos(math.pi / 4)] * 2))


def test_agent_never_crosses_a_wall_in_any_heading(walled_room):
    nav = _nav(walled_room)
    headings = torch.linspace(-math.pi, math.pi, 49)[:-1]
    n = len(headings)
    pose = torch.stack([torch.full((n,), 1.5), torch.full((n,), 1.0), headings], -1)
    scene = torch.zeros(n, dtype=torch.long)
    collided = torch.zeros(n, dtype=torch.bool)
    for _ in range(40):
        pose, hit = step_agents(
            pose, torch.full((n,), MOVE_FORWARD), nav, scene, 0.1, forward_step=0.25, turn_angle=0.5
        )
        collided |= hit
        assert (pose[:, 0] < 2.0).all(), "an agent crossed the wall at x = 2.0 m"
        assert is_navigable(nav, scene, pose[:, None, :2], 0.1).all()
    assert collided.all()  # every heading ends at a wall in a closed room


def test_sampler_draws_only_navigable_cells_and_covers_them(two_rooms):
    nav = _nav(two_rooms)
    sampler = NavigableSampler(nav)
    cells = sampler.sample(torch.zeros(5000, dtype=torch.long), torch.Generator().manual_seed(1))
    assert nav[0, cells[:, 0], cells[:, 1]].all()
    distinct = {tuple(c) for c in cells.tolist()}
    assert len(distinct) == int(nav.sum())  # 5000 draws over ~200 cells hit every one


def test_sampler_rejects_scene_without_navigable_cell():
    import pytest

    with pytest.raises(ValueError, match="no navigable cell"):
        NavigableSampler(torch.zeros(1, 3, 3, dtype=torch.bool))


def test_wrap_angle_range():
    theta = torch.from_numpy(np.linspace(-20, 20, 1001)).float()
    wrapped = wrap_angle(theta)
    assert (wrapped >= -math.pi).all() and (wrapped < math.pi).all()
    assert torch.allclose(torch.cos(wrapped), torch.cos(theta), atol=1e-5)


def test_kernel_moves_agents_exactly_as_the_torch_ops_on_sixty_twin_cases():
    # The walk of tests/test_twins.py checks three seeds of this case; sixty cover every cell size, step and
    # turn with headings at +-pi and poses on cell borders, and both outcomes of a forward move.
    twin = next(t for t in TWINS if t.name == "sim.step_agents")
    moved = blocked = 0
    for seed in range(60):
        (pose, *rest), kwargs, _ = CASES[twin.name](seed)
        out = [body(pose, *rest, **kwargs) for body in (twin.torch_impl, twin.kernel_impl)]
        assert_identical(*out)
        moved += int(((out[0][0][:, :2] != pose[:, :2]).any(1)).sum())
        blocked += int(out[0][1].sum())
    assert moved > 500 and blocked > 500  # both outcomes exercised
