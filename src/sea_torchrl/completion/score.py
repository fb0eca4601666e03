"""Score a saved completion checkpoint on a pair dataset: the recipe's report without training.

``python -m sea_torchrl.completion.score <checkpoint.pt> <pairs dir> <train pairs dir>... <out prefix>``
writes ``<out prefix>.md`` (the report of :func:`~sea_torchrl.completion.report.markdown`, bootstrap over
houses included), ``<out prefix>.json`` and ``<out prefix>_reliability.png``. The train pairs give the
class counts of the most-frequent baseline (the same as the recipe's). Used to put the v1 checkpoint and
the v2 one on the same val pairs (issue 15); a checkpoint is scored on the test pairs only once.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import torch


def score_checkpoint(
    checkpoint: str | Path,
    pairs: str | Path,
    train_pairs: list[str | Path],
    *,
    batch_size: int = 32,
    exact_labels: bool = False,
    resolution: float = 0.0375,
) -> dict[str, Any]:
    """The :func:`~sea_torchrl.completion.report.final_report` of ``checkpoint`` on the dataset ``pairs``."""
    from sea_torchrl.completion.baselines import unseen_class_counts
    from sea_torchrl.completion.data import load_pairs
    from sea_torchrl.completion.report import final_report, score_pairs
    from sea_torchrl.models.checkpoint import load_completion_checkpoint

    completion, confidence, _ = load_completion_checkpoint(checkpoint)
    counts = sum(unseen_class_counts(load_pairs(p)[0]) for p in train_pairs)
    data, _ = load_pairs(pairs)
    scored = score_pairs(
        completion, confidence, data, batch_size=batch_size, device="cpu", class_counts=counts,
        baselines=True, exact_labels=exact_labels,
    )
    return final_report(scored, counts, resolution)


def main(argv: list[str]) -> None:
    from sea_torchrl.completion.data import load_pairs
    from sea_torchrl.completion.plots import report_png
    from sea_torchrl.completion.report import markdown

    if len(argv) < 4:
        raise SystemExit(__doc__)
    checkpoint, pairs, *train, prefix = argv
    report = score_checkpoint(checkpoint, pairs, train)
    meta = load_pairs(pairs)[1]
    size = f"{meta['pairs']} pairs, {meta['num_scenes']} houses"
    title = f"{checkpoint} on {meta['split']} pairs {pairs} ({size})"
    title = title.replace(str(Path(pairs).parent) + "/", "")
    Path(prefix).parent.mkdir(parents=True, exist_ok=True)
    Path(f"{prefix}.md").write_text(markdown(report, title=title, timings={}))
    Path(f"{prefix}.json").write_text(json.dumps(report, indent=1))
    report_png(report, f"{prefix}_reliability.png", f"{Path(checkpoint).name}: {meta['split']} pairs")


if __name__ == "__main__":
    torch.set_num_threads(1)
    main(sys.argv[1:])
