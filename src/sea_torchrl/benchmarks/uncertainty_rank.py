"""Which per-cell uncertainty ranks the completed map's wrong cells best (MapEx's ensemble question).

``python -m sea_torchrl.benchmarks.uncertainty_rank [episodes] [periods]`` runs nearest-frontier val episodes
with completion on (the shipped checkpoint) and, at every decision after the first, scores the unseen cells
of each local map by

- ``1 - m_conf``: the confidence net (what the prediction-guided explorers use);
- ``1 - max softmax``: one pass of the completion net;
- ``flip ensemble``: one minus the mean probability, over the completion net's passes on the map and its
  three mirror images (test-time flips, mapped back), of the class the plain pass predicts; and the
  fraction of the four passes whose class differs from it (``flip disagreement``);

and prints the AUROC of each for "the completed cell is wrong" against the ground truth under the crop
(:func:`~sea_torchrl.completion.evaluation.auroc`), with the extra network passes each needs. The v1 nets
have no dropout and one head, so MC dropout and head ensembles are not available to compare.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import torch

from sea_torchrl.completion.data import truth_crop
from sea_torchrl.completion.evaluation import auroc

#: Mirror images of a (N, C, M, M) map: the dims each flips (its own inverse).
FLIPS = ((), (-1,), (-2,), (-1, -2))


def flip_passes(net: torch.nn.Module, m_proj: torch.Tensor) -> torch.Tensor:
    """(F, N, C, M, M) softmax probabilities of ``net`` on each mirror image of ``m_proj`` (N, M, M) uint8,
    mapped back to the map's frame."""
    out = []
    with torch.inference_mode():
        for dims in FLIPS:
            p = torch.softmax(net(m_proj.flip(dims) if dims else m_proj).float(), 1)
            out.append(p.flip(dims) if dims else p)
    return torch.stack(out)


def scores(m_proj: torch.Tensor, m_conf: torch.Tensor, probs: torch.Tensor,
           truth: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Per score name, the (scores, wrong) of the unseen cells: higher score = more likely wrong."""
    unseen = m_proj == 0
    plain = probs[0]
    pred = plain.argmax(1)  # (N, M, M), m_cmplt's class on unseen cells
    wrong = (pred != truth.long())[unseen]
    mean_pred = probs.gather(2, pred[None, :, None].expand(probs.shape[0], -1, 1, -1, -1))[:, :, 0].mean(0)
    votes = (probs.argmax(2) != pred[None]).float().mean(0)
    return {
        "1 - m_conf": ((1 - m_conf)[unseen], wrong),
        "1 - max softmax (one pass)": ((1 - plain.amax(1))[unseen], wrong),
        "flip ensemble: 1 - mean p(class)": ((1 - mean_pred)[unseen], wrong),
        "flip disagreement": (votes[unseen], wrong),
    }


def main(episodes: int = 10, periods: int = 6) -> str:
    """The markdown table of the module docstring, over ``episodes`` val episodes x ``periods`` decisions."""
    from sea_torchrl.config import CompletionConfig, EnvConfig
    from sea_torchrl.envs import make_env
    from sea_torchrl.episodes import reset_tensordict
    from sea_torchrl.evaluate import EvaluateConfig, episode_list, make_policy
    from sea_torchrl.transforms import MapCompletion
    from sea_torchrl.transforms.full_maps import full_maps

    cfg = EvaluateConfig(policy="nearest_frontier", split="val", episodes=episodes,
                         completion=CompletionConfig(enabled=True), env=EnvConfig(num_envs=episodes))
    _, eps = episode_list(cfg)
    env = make_env(replace(cfg, env=replace(cfg.env, split="val", num_scenes=max(e.scene for e in eps) + 1)),
                   num_envs=episodes)
    policy = make_policy(cfg, env.base_env.scenes.resolution)
    net = next(t for t in env.transform if isinstance(t, MapCompletion)).net
    td = env.reset(reset_tensordict(list(eps), env.device), set_state=True)
    pooled: dict[str, list] = {}
    for _ in range(periods):
        td = env.step(policy(td))["next"]
        truth = truth_crop(full_maps(env).ground_truth, td["agent_cell"], td["agent_local_cell"],
                           td["m_proj"].shape[-1])
        for name, (s, w) in scores(td["m_proj"], td["m_conf"], flip_passes(net, td["m_proj"]), truth).items():
            pooled.setdefault(name, []).append((s, w))
    flips = "3 completion passes"
    extra = {"1 - m_conf": "0 (the confidence net runs anyway)", "1 - max softmax (one pass)": "0",
             "flip ensemble: 1 - mean p(class)": flips, "flip disagreement": flips}
    cells = sum(int(w.numel()) for _, w in pooled["1 - m_conf"])
    lines = [f"AUROC for 'the completed cell is wrong', {cells} unseen cells of {episodes} val episodes x "
             f"{periods} decisions (nearest frontier, completion on)", "",
             "| score | AUROC | extra network passes per decision |", "|---|---:|---|"]
    for name, parts in pooled.items():
        s = torch.cat([p[0] for p in parts]).double()
        w = torch.cat([p[1] for p in parts])
        lines.append(f"| {name} | {auroc(s, w):.3f} | {extra[name]} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(main(*(int(a) for a in sys.argv[1:])))
