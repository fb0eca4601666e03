"""Batched geodesic distance fields on occupancy grids: the planner's replacement for scikit-fmm.

:func:`fmm_distance` gives, for a batch of maps at once, the field ``skfmm.distance(phi, dx=1, order=1)``
gives SemExp's planner one map at a time: distances in cells from each map's goal cells through its
traversible cells, ``inf`` where no path reaches. It runs on a CPU or CUDA with the same code, and re-solves
from the previous field (``init``) when the map changed a little.

**Discretisation.** The first-order upwind eikonal scheme, in cells: goal cells hold 0, and every other
traversible cell the value ``u`` with ``(u - a)^2 + (u - b)^2 = 1``, ``a = min(left, right)``,
``b = min(up, down)``, or ``u = min(a, b) + 1`` where ``|a - b| >= 1``. Goal cells count as traversible even
on an obstacle, as with SemExp's ``phi[goal] = 0``.

**Algorithm.** Fast sweeping (Zhao 2005) by diagonals: sweeping towards ``(+row, +col)``, the cells of one
anti-diagonal are independent and update as one vectorised op over the diagonal and the batch (exact
Gauss-Seidel); a sweep that lowers nothing proves the fixed point. The field is stored ``(row, col, map)``
padded by one cell, each sweep walks one family of diagonals both ways at once, starts at the first diagonal
that can change, and stays in the bounding box of the cells that can. :func:`sweep_job` prepares that work
and one of two bodies sweeps it: torch ops (any device), or on a CPU the compiled loop of
``planning._fmm_kernel``, which follows the same schedule and rounding and gives the same field bit for bit
(``backend``; the ``planning.fmm_sweeps`` pair of :data:`sea_torchrl.twins.TWINS`).

**Warm start.** ``init`` is a previous result for the same goal. Where cells became blocked, every old value
below the smallest old value among them is still exact; the others restart from ``inf`` and the sweeps
lower them to the new field. A map whose ``init`` is not 0 exactly on its goal cells restarts cold; a map
with nothing to update costs nothing.

``docs/planner.md`` has the derivation, the rejected alternatives and the measurements.

Examples:
    >>> import torch
    >>> free = torch.ones(1, 3, 4, dtype=torch.bool)
    >>> goal = torch.zeros(1, 3, 4, dtype=torch.bool)
    >>> goal[0, 0, 0] = True
    >>> fmm_distance(free, goal)[0]
    tensor([[0.0000, 1.0000, 2.0000, 3.0000],
            [1.0000, 1.7071, 2.5453, 3.4422],
            [2.0000, 2.5453, 3.2524, 4.0480]])
"""

from __future__ import annotations

import math

import torch

from sea_torchrl.backend import check_backend, use_kernel
from sea_torchrl.planning._fmm_shared import BIG, TO_INF, SweepJob


def fmm_distance(
    traversible: torch.Tensor,
    goal_mask: torch.Tensor,
    *,
    init: torch.Tensor | None = None,
    bbox: bool = True,
    max_sweeps: int | None = None,
    tol: float = 0.0,
    backend: str = "auto",
) -> torch.Tensor:
    """Geodesic distance, in cells, from each map's goal cells through its traversible cells.

    The field ``skfmm.distance(phi, dx=1, order=1)`` gives for ``phi = 1`` on traversible cells, 0 on goal
    cells, masked elsewhere (module docstring), for a batch of maps at once.

    Args:
        traversible: (N, H, W) bool, True where the agent may stand.
        goal_mask: (N, H, W) bool, the goal cells: distance 0, traversible even on an obstacle. A map with no
            goal cell gets ``inf`` everywhere.
        init: optional (N, H, W) float32, an earlier result of this function for the same ``goal_mask`` and
            any earlier ``traversible``; only what the change of map can affect is re-solved. A map whose
            ``init`` is not 0 exactly on its goal cells is solved cold, so the last field is always safe.
        bbox: sweep only the bounding box, over the batch, of the cells that can change; a speed switch that
            does not change the result.
        max_sweeps: cap on sweeps, each one family of diagonals walked both ways (about 2 plus 1 per turn of
            the longest shortest path); None sweeps until nothing changes. A capped field is an upper bound.
        tol: a cell lowered by at most ``tol`` cells is not counted as changed, so its neighbours are not
            revisited for it; 0 gives the fixed point of the scheme up to float32 rounding.
        backend: who runs the sweeps, one of :data:`~sea_torchrl.backend.BACKENDS`: torch ops (any device)
            or, on a CPU, the compiled loop of ``planning._fmm_kernel``, which computes the
            same field bit for bit without the per-diagonal dispatch (``auto``: the kernel on a CPU).

    Returns:
        (N, H, W) float32 distances in cells, on the input device: 0 on goal cells, ``inf`` on
        non-traversible cells and on cells no path reaches.

    Raises:
        TypeError: a mask is not a bool tensor, or ``init`` is not float32.
        ValueError: the masks are not (N, H, W), shapes or devices differ, ``init`` has negative or NaN
            values, ``max_sweeps`` < 0, ``tol`` < 0, or ``backend`` is not one of the backends.

    Examples:
        >>> import torch
        >>> free = torch.ones(2, 1, 5, dtype=torch.bool)
        >>> free[1, 0, 2] = False  # a wall cuts map 1
        >>> goal = torch.zeros(2, 1, 5, dtype=torch.bool)
        >>> goal[:, 0, 0] = True
        >>> d = fmm_distance(free, goal)
        >>> d[:, 0]
        tensor([[0., 1., 2., 3., 4.],
                [0., 1., inf, inf, inf]])
        >>> free[0, 0, 3] = False  # a new obstacle: re-solve from the previous field
        >>> fmm_distance(free, goal, init=d)[:, 0]
        tensor([[0., 1., 2., inf, inf],
                [0., 1., inf, inf, inf]])
    """
    _check_inputs(traversible, goal_mask, init, max_sweeps, tol)
    kernel = use_kernel(check_backend(backend), traversible.device)
    field, job = sweep_job(traversible, goal_mask, init, bbox)
    if job is not None:
        if kernel:
            from sea_torchrl.planning._fmm_kernel import sweep_box_kernel  # noqa: PLC0415 - numba loads slowly

            sweep_box_kernel(job, max_sweeps, tol)
        else:
            _sweep_box_torch(job, max_sweeps, tol)
    return field


def sweep_job(traversible: torch.Tensor, goal_mask: torch.Tensor, init: torch.Tensor | None,
              bbox: bool) -> tuple[torch.Tensor, SweepJob | None]:
    """The start field, and what the sweeps must do to it (None: nothing, the start field is the result).

    Takes :func:`fmm_distance`'s arguments, checked. Unreached free cells next to reached ones may be
    lowered (cold: the goal's neighbours). Maps with none keep their start field; the others need sweeping
    only around their unreached free cells.
    """
    free = traversible | goal_mask
    field, reached = _start_field(free, goal_mask, init)
    seeds = free & ~reached & _cross(reached)
    work = _any_per_map(seeds)
    if not bool(work.any()):
        return field, None
    maps = slice(None) if bool(work.all()) else work.nonzero().flatten()
    rows, cols = slice(None), slice(None)
    if bbox:
        # One more cell each side: the reached neighbours the sweeps read.
        r0, r1, c0, c1 = _bounding_box((free & ~reached)[maps])
        rows, cols = slice(max(r0 - 1, 0), r1 + 1), slice(max(c0 - 1, 0), c1 + 1)
    return field, SweepJob(field, free, goal_mask, maps, rows, cols, seeds[maps, rows, cols].any(0))


def _sweep_box_torch(job: SweepJob, max_sweeps: int | None, tol: float) -> None:
    """The sweeps of ``job`` in torch ops: ``job.field``'s box lowered in place (:class:`_Sweeper`)."""
    maps, rows, cols = job.maps, job.rows, job.cols
    box = (maps, rows, cols)
    sweeper = _Sweeper(job.free[box], job.goal_mask[box], job.field[box], tol)
    sweeper.solve(job.seeds, max_sweeps)
    job.field[box] = sweeper.distances()


def _check_inputs(traversible: torch.Tensor, goal_mask: torch.Tensor, init: torch.Tensor | None,
                  max_sweeps: int | None, tol: float) -> None:
    """Raise ``TypeError``/``ValueError`` naming the first bad argument, before any work."""
    for name, t in (("traversible", traversible), ("goal_mask", goal_mask)):
        if not isinstance(t, torch.Tensor) or t.dtype != torch.bool:
            raise TypeError(f"{name} must be a bool tensor, got {getattr(t, 'dtype', type(t).__name__)}")
    if traversible.ndim != 3 or 0 in traversible.shape[1:]:
        raise ValueError(f"traversible must be (N, H, W), H, W >= 1, got shape {tuple(traversible.shape)}")
    others = {"goal_mask": goal_mask} if init is None else {"goal_mask": goal_mask, "init": init}
    for name, t in others.items():
        if t.shape != traversible.shape:
            raise ValueError(f"{name} has shape {tuple(t.shape)}, traversible {tuple(traversible.shape)}")
        if t.device != traversible.device:
            raise ValueError(f"{name} is on {t.device}, traversible on {traversible.device}: use one device")
    if init is not None:
        if init.dtype != torch.float32:
            raise TypeError(f"init must be float32 (an fmm_distance result), got {init.dtype}")
        if init.numel() and not bool(init.amin() >= 0):
            raise ValueError("init must be >= 0 and not NaN (an fmm_distance result)")
    if max_sweeps is not None and max_sweeps < 0:
        raise ValueError(f"max_sweeps must be None or >= 0, got {max_sweeps}")
    if not tol >= 0:
        raise ValueError(f"tol must be >= 0 cells, got {tol}")


def _start_field(free: torch.Tensor, goal_mask: torch.Tensor,
                 init: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
    """The (N, H, W) float32 field to sweep down from, and the (N, H, W) bool cells it has reached.

    The field is 0 on goal cells, keeps the ``init`` values that are still exact and is ``inf`` elsewhere:
    values at or above the lowest old value of a newly blocked cell may depend on it (module docstring), and
    maps whose zeros are not exactly their goal cells have another goal.
    """
    cold = torch.full(goal_mask.shape, math.inf, device=goal_mask.device)
    if init is None:
        return cold.masked_fill_(goal_mask, 0.0), goal_mask
    blocked = (init < math.inf) & ~free
    lowest_blocked = init.masked_fill(~blocked, math.inf).flatten(1).amin(1)
    same_goal = ~_any_per_map((init == 0) ^ goal_mask) & _any_per_map(goal_mask)
    keep = free & (init < lowest_blocked[:, None, None]) & same_goal[:, None, None]
    return torch.where(keep, init, cold).masked_fill_(goal_mask, 0.0), keep | goal_mask


def _any_per_map(mask: torch.Tensor) -> torch.Tensor:
    """(N,) bool: whether each map of a (N, H, W) bool mask has a True cell (read as bytes: 20x faster)."""
    return mask.flatten(1).view(torch.uint8).amax(1).bool()


def _bounding_box(mask: torch.Tensor) -> tuple[int, int, int, int]:
    """Half-open ``(row0, row1, col0, col1)`` around the True cells of all maps of a (N, H, W) bool mask,
    which has some."""
    as_bytes = mask.view(torch.uint8)  # reductions over bytes are much faster than Tensor.any
    rows = as_bytes.amax((0, 2)).nonzero().flatten().tolist()
    cols = as_bytes.amax((0, 1)).nonzero().flatten().tolist()
    return rows[0], rows[-1] + 1, cols[0], cols[-1] + 1


def _cross(mask: torch.Tensor) -> torch.Tensor:
    """Cells of a (..., H, W) bool ``mask`` that have a 4-neighbour in it."""
    out = torch.zeros_like(mask)
    out[..., 1:, :] |= mask[..., :-1, :]
    out[..., :-1, :] |= mask[..., 1:, :]
    out[..., :, 1:] |= mask[..., :, :-1]
    out[..., :, :-1] |= mask[..., :, 1:]
    return out


class _Sweeper:
    """A batch's field ``(H + 2, W + 2, N)``, padded by one ``BIG`` cell, and its diagonal sweeps.

    Diagonal ``k`` of family 0 holds the padded cells with ``row + col = k``; of family 1, those with
    ``col - row + H + 1 = k``. Interior cells lie on ``k = 2 .. H + W`` in both, and diagonals ``k`` and
    ``H + W + 2 - k`` are equally long.
    """

    def __init__(self, free: torch.Tensor, goal: torch.Tensor, field: torch.Tensor, tol: float):
        n, h, w = free.shape
        dev = free.device
        self.h, self.w, self.n, self.tol = h, w, n, tol
        free, goal, field = free.permute(1, 2, 0), goal.permute(1, 2, 0), field.permute(1, 2, 0)
        self.u = torch.full((h + 2, w + 2, n), BIG, device=dev)
        self.u[1:-1, 1:-1] = field.clamp_max(BIG)
        # Added to every update: 0 where it applies, BIG on goal and blocked cells, which keeps them.
        self.p = torch.full_like(self.u, BIG)
        self.p[1:-1, 1:-1].copy_(goal | ~free).mul_(BIG)
        # Lowered cells, padded to 8 maps a cell so that "any map" reads 8 bytes at once as one int64.
        self.changed = torch.zeros(h + 2, w + 2, -(-n // 8) * 8, dtype=torch.bool, device=dev)
        self.two = torch.tensor(2.0, device=dev)
        self.views: dict[tuple[int, ...], tuple[torch.Tensor, ...]] = {}

    def _first(self, fam: int, k: int) -> tuple[int, int]:
        """Padded flat cell index of the top cell of diagonal ``k`` of ``fam``, and the diagonal's length."""
        h, w = self.h, self.w
        if fam == 0:
            r0, r1 = max(1, k - w), min(h, k - 1)
            return r0 * (w + 2) + k - r0, r1 - r0 + 1
        j = k - h - 1
        r0, r1 = max(1, 1 - j), min(h, w - j)
        return r0 * (w + 2) + r0 + j, r1 - r0 + 1

    def _views(self, fam: int, k_up: int, up: bool, down: bool) -> tuple[torch.Tensor, ...]:
        """(value, left, right, up, down, penalty, lowered) views, each (1 or 2, length, N), of diagonal
        ``k_up`` (if ``up``) and ``H + W + 2 - k_up`` (if ``down``) of ``fam``, memoised."""
        key = (fam, k_up, up, down)
        if key not in self.views:
            ks = [k for k, on in ((k_up, up), (self.h + self.w + 2 - k_up, down)) if on]
            starts = sorted({self._first(fam, k)[0] for k in ks})  # a view's strides must be positive
            n, n8, wp = self.n, self.changed.shape[-1], self.w + 2
            size = (len(starts), self._first(fam, k_up)[1], n)
            steps = (starts[-1] - starts[0] or 1, wp - 1 if fam == 0 else wp + 1)

            def view(t: torch.Tensor, delta: int = 0, per_cell: int = n) -> torch.Tensor:
                return t.as_strided(size, (steps[0] * per_cell, steps[1] * per_cell, 1),
                                    (starts[0] + delta) * per_cell)

            u = self.u
            self.views[key] = (view(u), view(u, -1), view(u, 1), view(u, -wp), view(u, wp), view(self.p),
                               view(self.changed, per_cell=n8))
        return self.views[key]

    def _update(self, views: tuple[torch.Tensor, ...]) -> None:
        """Upwind update of one view set, in place; marks the cells it lowers in ``self.changed``.

        With ``a = min(left, right)``, ``b = min(up, down)`` and ``d = min(|a - b|, 1)`` the update is
        ``min(a, b) + (d + sqrt(2 - d^2)) / 2``: clamping ``d`` at 1 gives the one-sided ``min(a, b) + 1``
        without a branch. The root is ``e * rsqrt(e)``: torch runs ``sqrt`` on several threads from 2048
        elements, and on a CPU that other processes keep busy each call could then wait milliseconds for
        a thread (measured: a 240x240 batch 25x slower); ``rsqrt`` stays on one thread, as fast here.
        """
        cur, left, right, up, down, pen, chg = views
        a = torch.minimum(left, right)
        b = torch.minimum(up, down)
        new = torch.minimum(a, b)
        d = a.sub_(b).abs_().clamp_max_(1.0)
        e = torch.addcmul(self.two, d, d, value=-1.0)
        d.addcmul_(e, torch.rsqrt(e))
        new.add_(pen).add_(d, alpha=0.5)
        torch.lt(new + self.tol if self.tol else new, cur, out=chg)
        torch.minimum(cur, new, out=cur)

    def sweep(self, fam: int, dirty: torch.Tensor) -> torch.Tensor:
        """Sweep the diagonals of ``fam`` both ways at once; returns the (H, W) bool cells lowered.

        ``dirty`` (H, W) bool marks the cells that may disagree with their neighbours: nothing can change
        before the first diagonal holding one, so each direction starts there.
        """
        h, top = self.h, self.h + self.w
        rows, cols = dirty.nonzero().unbind(1)
        k = rows + cols + 2 if fam == 0 else cols - rows + h + 1
        first_up, first_down = int(k.min()), int(k.max())
        self.changed.zero_()
        for k_up in range(min(first_up, top + 2 - first_down), top + 1):
            self._update(self._views(fam, k_up, k_up >= first_up, top + 2 - k_up <= first_down))
        return self.changed[1:-1, 1:-1].view(torch.int64).any(-1)

    def solve(self, seeds: torch.Tensor, max_sweeps: int | None) -> None:
        """Sweep, alternating families, from the (H, W) bool ``seeds`` until nothing changes or
        ``max_sweeps`` sweeps are done."""
        dirty, fam, count = seeds, 0, 0
        while bool(dirty.any()) and (max_sweeps is None or count < max_sweeps):
            dirty, fam, count = _cross(self.sweep(fam, dirty)), 1 - fam, count + 1

    def distances(self) -> torch.Tensor:
        """(N, H, W) float32 view of the field, ``inf`` where ``BIG``."""
        # A 2-D transpose of the whole buffer, then the crop: 5x faster than copying the permuted crop.
        d = self.u.view(-1, self.n).t().contiguous()
        # Scaling by 2^30 and back is exact for distances and overflows BIG to inf: 3x faster than a where.
        d.mul_(TO_INF).div_(TO_INF)
        return d.view(self.n, self.h + 2, self.w + 2)[:, 1:-1, 1:-1]
