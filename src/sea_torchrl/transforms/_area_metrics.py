"""`AreaMetrics`: the shell shared by the coverage metrics of a full map, projected or completed."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from sea_torchrl.mapping.metrics import accurate_semantic_coverage, coverage_area
from sea_torchrl.transforms.base import EnvTransform


def exact_areas(labels: torch.Tensor, truth: torch.Tensor, resolution: float) -> torch.Tensor:
    """(n, 2) float64 m^2: coverage and accurate semantic coverage of (n, F, F) uint8 ``labels`` against
    ``truth``, counted over the whole maps."""
    cover = coverage_area(labels, resolution).double()
    return torch.stack((cover, accurate_semantic_coverage(labels, truth, resolution).double()), 1)


class AreaMetrics(EnvTransform):
    """Writes two areas per env, each (N, 1) float32 m^2, under its two out keys (coverage first).

    A subclass keeps its areas in ``state.areas``, (N, 2) float64 m^2, and calls :meth:`_write_areas`.
    """

    def _write_areas(self, areas: torch.Tensor, out: TensorDictBase) -> None:
        cov, asc = self.out_keys
        out.set(cov, areas[:, :1].to(torch.float32))
        out.set(asc, areas[:, 1:].to(torch.float32))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = observation_spec.shape, observation_spec.device
        for key in self.out_keys:
            observation_spec[key] = Unbounded(shape=(*shape, 1), dtype=torch.float32, device=device)
        return observation_spec
