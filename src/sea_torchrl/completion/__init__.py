"""Data, baselines, metrics and trainer of SEA's local map completion and confidence (paper III.B).

- :mod:`~sea_torchrl.completion.data`: pairs of projected and ground-truth local crops collected by explorers
  on a split, stored as a TensorDict memmap on disk (:func:`~sea_torchrl.completion.data.collect_pairs`,
  :func:`~sea_torchrl.completion.data.load_pairs`).
- :mod:`~sea_torchrl.completion.baselines`: the most-frequent-class and nearest-observed-label predictors.
- :mod:`~sea_torchrl.completion.evaluation`: unseen-cell accuracy, per-class IoU, AUROC and calibration error.
- :mod:`~sea_torchrl.completion.trainer`: completion then confidence, resumable, with the final val report.

``python -m sea_torchrl.train recipe=completion`` runs all of it (``docs/completion.md``).
"""
