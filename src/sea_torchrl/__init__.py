"""sea_torchrl: SEA (semantic map prediction for active exploration) as a batched TorchRL pipeline."""

__version__ = "0.1.0"
