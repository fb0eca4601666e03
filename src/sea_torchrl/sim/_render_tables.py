"""The ray caster's shared pieces: the constants, tables and packed grids that its torch ops
(:mod:`sea_torchrl.sim.render`) and its CPU kernel (``sim/_render_kernel.py``) both read.

:class:`CameraTables` hold the per-camera constants (sample distances, row gains, ...) on one device;
:class:`SceneGrids` the bordered lookup grids of one scene batch, each cell's height above the camera and
class code packed into one float32 by :func:`pack_height_code`, so that one gather reads both.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

#: Bit set in a cell's class code when the cell carries a wall decoration (the 41 classes use bits 0..5).
DECOR_FLAG = 128
#: Heights closer than this (metres) are one surface when deciding whether a face separates two samples:
#: packed heights keep 16 significant bits (3e-5 m at 2 m, see :func:`pack_height_code`).
HEIGHT_TOLERANCE = 1e-3
#: Horizontal distance in cells given to samples beyond a column's range: they land outside every grid,
#: where cells are empty, so they never hit.
FAR_CELLS = 1.0e6


def pack_height_code(rel_height: torch.Tensor, code: torch.Tensor) -> torch.Tensor:
    """Float32 heights carrying a uint8 code in their lowest 8 mantissa bits, so that one gather reads both.

    The height is rounded to 16 significant bits first (relative error below 2**-16).

    Args:
        rel_height: (...) float32, metres (finite or -inf; -inf must carry code 0).
        code: (...) integer codes in [0, 256).

    Returns:
        (...) float32; ``packed.view(torch.int32) & 255`` is the code.

    Examples:
        >>> packed = pack_height_code(torch.tensor([-0.88, 1.62]), torch.tensor([2, 129]))
        >>> (packed.view(torch.int32) & 255).tolist(), torch.allclose(packed, torch.tensor([-0.88, 1.62]))
        ([2, 129], True)
    """
    bits = rel_height.view(torch.int32)
    # Round to nearest at bit 8 (-inf stays as it is), then put the code in the freed byte.
    rounded = torch.where(torch.isfinite(rel_height), (bits + 128) & ~255, bits)
    return (rounded | code.to(torch.int32)).view(torch.float32)


@dataclass(frozen=True)
class CameraTables:
    """Per-camera constants on one device (k = sample, K of them plus a no-hit sentinel; c = column), built
    by :class:`~sea_torchrl.sim.render.RayCaster`."""

    sample_cells: torch.Tensor  # (1, K+1, w) float32: d_k in cells; FAR_CELLS past the column's range
    row_gain: torch.Tensor  # (1, K, w) float32: -fy / (cos(alpha_c) d_k), rows per metre of height
    front: torch.Tensor  # (1, K, w) float32: forward distance of the near edge of each sample, metres
    inv_up: torch.Tensor  # (h_low, 1) float32: 1 / up_r of the rows below the horizon
    ceil_gain: torch.Tensor  # (1, 1, w) float32: 1 / (cos(alpha_c) step), samples per forward metre
    up: torch.Tensor  # (h,) float32: up_r, the ray's rise per unit forward distance of each row
    column_angle: torch.Tensor  # (w,) float32: alpha_c, radians, positive to the left
    in_range: torch.Tensor  # (w,) int64: samples within each column's range (the others are at FAR_CELLS)
    # sample_cells, row_gain and front as contiguous (3, w, K+1) float32, column by column: the CPU kernel
    # walks one column's samples in order (1.4x faster than striding through the (K, w) tables).
    by_column: torch.Tensor
    row_shift: torch.Tensor  # () float32: cy + 0.5; floor(cy + 0.5 - x) = ceil(cy - 0.5 - x) off integers
    column: torch.Tensor  # (1, 1, w) float32: c, the column index
    width: torch.Tensor  # () float32: w, the image width
    half: torch.Tensor  # () float32: -0.5, rounds a ceiling distance up to the next sample centre
    flag_word: torch.Tensor  # () int64: DECOR_FLAG in each byte of a word
    byte_offsets: torch.Tensor  # (8,) int64: 0..7, the bytes of a word


@dataclass(frozen=True)
class SceneGrids:
    """Lookup grids of one :class:`~sea_torchrl.sim.scene.SceneTensors`, each scene bordered by one ring of
    empty cells, built by :class:`~sea_torchrl.sim.render.RayCaster`."""

    source: tuple  # the scene tensors these grids were built from, with their version counters
    cells: torch.Tensor  # (P*(H+2)*(W+2),) float32: height - mount_height, code packed in; -inf outside
    decor_id: torch.Tensor  # (P*(H+2)*(W+2),) int32: row of ``decor`` of each decorated cell
    decor: torch.Tensor  # (D, 3) float32: bottom (m), top (m) and class of each decorated cell
    shape: tuple[int, int]  # (H+2, W+2): rows and columns of a bordered grid
    width: torch.Tensor  # () float32: W+2
    ceiling_rows: int  # top image rows whose ceiling can lie within range (lowest ceiling of the batch)


__all__ = ["DECOR_FLAG", "HEIGHT_TOLERANCE", "FAR_CELLS", "pack_height_code", "CameraTables", "SceneGrids"]
