"""Every stage that has two implementations, torch ops and a compiled CPU kernel, giving the same numbers.

:data:`TWINS` is the one table of those pairs. Each entry names the stage and its two bodies, which take the
same arguments as the public dispatcher that picks between them (see :mod:`sea_torchrl.backend`). One
test, ``tests/test_twins.py``, walks the table and checks every pair bit for bit on the inputs of
``tests/twin_cases.py``; a pair added here without inputs there fails that test.

Importing this module imports the kernels (numba): the package itself never needs to.

Examples:
    >>> names = [t.name for t in TWINS]
    >>> len(names) == len(set(names))
    True
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Twin:
    """One stage, two bodies: ``torch_impl(*args)`` and ``kernel_impl(*args)`` must agree bit for bit.

    Attributes:
        name: ``<subpackage>.<stage>``, unique; the key of its inputs in ``tests/twin_cases.py``.
        torch_impl: the torch-ops body (any device; the reference).
        kernel_impl: the numba CPU body, same signature (CPU tensors only).
    """

    name: str
    torch_impl: Callable
    kernel_impl: Callable


def _table() -> tuple[Twin, ...]:
    twins: list[Twin] = []
    # --- sim (the simulator's twins are listed below this line)
    from sea_torchrl.sim import _motion_kernel, motion  # noqa: PLC0415 - numba loads slowly

    twins.append(Twin("sim.step_agents", motion._step_agents_torch, _motion_kernel.step_agents_kernel))
    from sea_torchrl.sim import _render_kernel, render  # noqa: PLC0415

    twins.append(Twin("sim.render", render.RayCaster._render_torch, _render_kernel.render_kernel))
    from sea_torchrl.sim import _segmentation_kernel, _torch_random_kernel, _uniform_noise  # noqa: PLC0415

    twins.append(Twin("sim.corrupt_labels", _uniform_noise._corrupt_labels_torch,
                      _segmentation_kernel.corrupt_labels_kernel))
    twins.append(Twin("sim.random_words", _uniform_noise._random_words_torch,
                      _torch_random_kernel.int64_words))
    from sea_torchrl.sim import _viewpoint_kernel, _viewpoint_noise  # noqa: PLC0415

    twins.append(Twin("sim.viewpoint_noise", _viewpoint_noise.viewpoint_noise_torch,
                      _viewpoint_kernel.viewpoint_noise_kernel))
    # --- mapping (the mapping's twins are listed below this line)
    from sea_torchrl.mapping import (  # noqa: PLC0415 - numba loads slowly
        _crop_kernel,
        _fusion_kernel,
        _metrics_kernel,
        _near_floor_kernel,
        _projection_kernel,
        crops,
        fusion,
        metrics,
        near_floor,
        projection,
    )

    twins.append(Twin("mapping.project_frame", projection._project_frame_torch,
                      _projection_kernel.project_frame_kernel))
    twins.append(Twin("mapping.fuse_window", fusion._fuse_window_torch, _fusion_kernel.fuse_window_kernel))
    twins.append(Twin("mapping.coverage_deltas", metrics._coverage_deltas_torch,
                      _metrics_kernel.coverage_deltas_kernel))
    twins.append(Twin("mapping.mark_near_floor", near_floor._mark_near_floor_torch,
                      _near_floor_kernel.mark_near_floor_kernel))
    twins.append(Twin("mapping.crop_at", crops._crop_at_torch, _crop_kernel.crop_at_kernel))
    # --- planning (the planner's twins are listed below this line)
    from sea_torchrl.planning import _controller_kernel as ck  # noqa: PLC0415 - numba loads slowly
    from sea_torchrl.planning import _fmm_kernel, controller, dilate, fmm, waypoints, windows  # noqa: PLC0415

    twins.append(Twin("planning.fmm_sweeps", fmm._sweep_box_torch, _fmm_kernel.sweep_box_kernel))
    twins.append(Twin("planning.or_window", windows._or_window_torch, ck.or_window_kernel))
    twins.append(Twin("planning.stamp_new_obstacles", dilate._stamp_new_obstacles_torch,
                      ck.stamp_new_obstacles_kernel))
    twins.append(Twin("planning.pending_changes", controller._pending_changes_torch,
                      ck.pending_changes_kernel))
    twins.append(Twin("planning.lowest_reachable", waypoints._lowest_reachable_torch,
                      ck.lowest_reachable_kernel))
    return tuple(twins)


#: Every torch-op / CPU-kernel pair of the package.
TWINS: tuple[Twin, ...] = _table()
