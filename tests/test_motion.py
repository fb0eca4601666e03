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


def test_kernel_moves_agents_exactly_as_the_torch_ops():
    # Random navigable grids, poses (some on cell borders, some at headings of +-pi), actions, cell sizes
    # and steps: the compiled loop must round every product and sum as the separate torch ops do.
    gen = torch.Generator().manual_seed(0)
    moved = blocked = 0
    for trial in range(60):
        p, h, w, n = 3, 60, 70, 64
        res = (0.05, 0.0375, 0.1, 0.025)[trial % 4]
        nav = torch.rand(p, h, w, generator=gen) > 0.3
        pose = torch.rand(n, 3, generator=gen) * torch.tensor([w * res, h * res, 2 * math.pi])
        pose[:, 2] -= math.pi
        if trial % 5 == 0:
            pose[:, 2] = torch.tensor([math.pi, -math.pi, math.pi - 1e-7, -math.pi + 1e-7] * (n // 4))
        if trial % 7 == 0:
            pose[:, :2] = torch.round(pose[:, :2] / res) * res
        action = torch.randint(3, (n,), generator=gen)
        scene = torch.randint(p, (n,), generator=gen)
        step, turn = (0.25, 0.1, 0.3)[trial % 3], math.radians((30, 10, 45)[trial % 3])
        out = [step_agents(pose, action, nav, scene, res, forward_step=step, turn_angle=turn, backend=b)
               for b in ("torch", "kernel")]
        assert torch.equal(out[0][0], out[1][0]) and torch.equal(out[0][1], out[1][1])
        moved += int(((out[0][0][:, :2] != pose[:, :2]).any(1)).sum())
        blocked += int(out[0][1].sum())
    assert moved > 500 and blocked > 500  # both outcomes exercised
