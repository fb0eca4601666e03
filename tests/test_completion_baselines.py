"""The two completion baselines on hand-made maps, and the nearest fill against a brute-force search."""

import torch
from tensordict import TensorDict

from sea_torchrl.completion.baselines import most_frequent_fill, nearest_label_fill, unseen_class_counts


def brute_nearest(m: torch.Tensor) -> torch.Tensor:
    """Every unseen cell against every observed cell; ties to the first observed cell in row-major order."""
    out = m.clone()
    for b in range(m.shape[0]):
        seen = torch.nonzero(m[b] != 0)
        if len(seen) == 0:
            continue
        for r, c in torch.nonzero(m[b] == 0).tolist():
            d2 = (seen[:, 0] - r) ** 2 + (seen[:, 1] - c) ** 2
            best = int(torch.nonzero(d2 == d2.min())[0])
            out[b, r, c] = m[b, seen[best, 0], seen[best, 1]]
    return out


def test_nearest_fill_on_a_hand_made_map():
    m = torch.tensor([[
        [0, 0, 0, 0, 0],
        [0, 3, 0, 0, 0],
        [0, 0, 0, 0, 5],
        [0, 0, 0, 0, 0],
    ]], dtype=torch.uint8)
    # (2, 2): 3 at distance^2 2, 5 at 4; (1, 3): 5 at 2, 3 at 4; (0, 3): 3 at 5, 5 at 5: tie, 3 comes first.
    assert nearest_label_fill(m)[0].tolist() == [
        [3, 3, 3, 3, 5],
        [3, 3, 3, 5, 5],
        [3, 3, 3, 5, 5],
        [3, 3, 3, 5, 5],
    ]


def test_nearest_fill_equals_brute_force_and_keeps_observed_cells():
    gen = torch.Generator().manual_seed(0)
    labels = torch.randint(1, 41, (6, 24, 24), generator=gen, dtype=torch.uint8)
    seen = torch.rand(6, 24, 24, generator=gen) < torch.tensor([0.02, 0.1, 0.3, 0.6, 0.9, 0.0])[:, None, None]
    seen[:, 5:15, 5:15] &= torch.rand(6, 10, 10, generator=gen) < 0.9  # blobs with holes
    m = torch.where(seen, labels, 0).to(torch.uint8)
    filled = nearest_label_fill(m, chunk=5)  # 24 rows in chunks of 5: a short last chunk
    assert torch.equal(filled, brute_nearest(m))
    assert torch.equal(filled[seen], m[seen])
    assert (filled[5] == 0).all()  # nothing observed: left void


def test_most_frequent_fill_and_counts():
    truth = torch.tensor([[[2, 2, 1, 0]], [[1, 1, 1, 2]]], dtype=torch.uint8)
    unseen = torch.tensor([[[True, True, False, True]], [[False, True, True, False]]])
    counts = unseen_class_counts(TensorDict(truth=truth, unseen=unseen, batch_size=[2]), chunk=1,
                                 num_classes=4)
    assert counts.tolist() == [1, 2, 2, 0]  # 1 and 2 tie: the lower class wins
    m_proj = torch.tensor([[[0, 4, 0]]], dtype=torch.uint8)
    assert most_frequent_fill(m_proj, counts).tolist() == [[[1, 4, 1]]]
