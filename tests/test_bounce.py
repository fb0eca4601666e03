import torch

from sea_torchrl.planning.bounce import BouncePolicy
from sea_torchrl.sim.motion import MOVE_FORWARD


def test_forward_until_blocked_then_one_turn_run_in_one_direction():
    policy = BouncePolicy(3, torch.Generator().manual_seed(4))
    free, hit = torch.zeros(3, 1, dtype=torch.bool), torch.tensor([[True], [False], [True]])
    assert policy(free).tolist() == [MOVE_FORWARD] * 3
    first = policy(hit)
    assert first[1] == MOVE_FORWARD and first[0] != MOVE_FORWARD and first[2] != MOVE_FORWARD
    runs = [first]
    while (runs[-1] != MOVE_FORWARD).any():
        runs.append(policy(free))
    actions = torch.stack(runs)  # (T, 3)
    for env in (0, 2):
        turns = actions[:, env][actions[:, env] != MOVE_FORWARD]
        assert 1 <= len(turns) <= 6 and (turns == turns[0]).all()  # one direction per bounce


def test_seeded_policies_repeat():
    flags = torch.rand(50, 4, 1, generator=torch.Generator().manual_seed(0)) < 0.3
    a = BouncePolicy(4, torch.Generator().manual_seed(1))
    b = BouncePolicy(4, torch.Generator().manual_seed(1))
    assert all(torch.equal(a(f), b(f)) for f in flags)
