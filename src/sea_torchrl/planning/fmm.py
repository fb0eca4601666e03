"""Batched geodesic distance fields on occupancy grids: the planner's replacement for scikit-fmm.

SemExp and Neural-SLAM (``fmm_planner.py``) call ``skfmm.distance`` once per map and step. Here one call
solves a whole batch, on CPU or CUDA with the same code, and can re-solve from the previous field. On a CPU
the sweeps run by default as the compiled loop of :mod:`~sea_torchrl.planning.fmm_kernel`, which follows the
torch ops' schedule and rounding and gives the same field bit for bit (``backend``).

**Discretisation.** The first-order upwind eikonal scheme of ``skfmm.distance(phi, dx=1, order=1)``, in
cells: goal cells hold 0, and every other traversible cell the value ``u`` with ``(u - a)^2 + (u - b)^2 = 1``,
``a = min(left, right)``, ``b = min(up, down)``, or ``u = min(a, b) + 1`` where ``|a - b| >= 1``. This is
SemExp's call, ``phi = ma.masked_values(traversible, 0); phi[goal] = 0``: skfmm freezes ``phi == 0`` cells
at 0, and as ``phi`` never changes sign it marches every other value from them, with no interface offset
(``phi = -1`` on the goal puts the zero contour half a cell out: distances about 0.5 less than these).
Goal cells count as traversible even on an obstacle, as there. ``docs/planner.md`` has the details.

**Algorithm.** Fast sweeping (Zhao 2005) by diagonals. Sweeping towards ``(+row, +col)``, a cell reads its
up and left neighbours from this sweep, so the cells of one anti-diagonal are independent and update as one
vectorised op over the diagonal and the batch: exact Gauss-Seidel. The other directions walk the
anti-diagonals backwards and the diagonals both ways. Values only decrease, so a sweep that lowers nothing
proves a fixed point. In eager torch a diagonal's 13 ops cost about 17 us of dispatch plus 2.4 ns per cell,
so the speed comes from doing fewer of them:

- the field is stored ``(row, col, map)`` padded by one cell, so a diagonal and its neighbours are strided
  views with the batch contiguous (with ``(map, row, col)`` each cell is its own cache line: 2x slower);
- each sweep walks one family both ways at once: diagonals ``k`` and ``H + W + 2 - k`` have equal lengths,
  so one op set updates a (2, length, N) view of both (half the op sets: 1.33x faster);
- a direction starts at the first diagonal holding a cell whose neighbour was lowered since the cell was
  last updated; the sweeps stay in the bounding box of the cells that can still change;
- a warm start re-solves only the cells whose old value may be stale (below).

Measured on a 2-core CPU, 64 indoor 128x128 maps, goal about 40 cells away (``sea_torchrl.benchmarks.fmm``,
table in ``docs/planner.md``): a cold solve takes 8 sweeps, about 114 ms against 129 ms for a loop of
scikit-fmm, so about parity. Mazes are the bad case (161 sweeps for 81x81: 20x slower than scikit-fmm), as
every turn of a path costs a sweep. Rejected, as measured before this module: 3x3 min-pool relaxation (15x
slower than the loop), a row-parallel sweep (slow to converge), ``torch.compile`` (80 s to compile); and as
measured here: ``(map, row, col)`` strided diagonals (1.7x slower than the loop), Jacobi fast-iterative
active lists (one cell per iteration: 1.1 s for a warm re-solve), resetting only the dependency shadow of
new obstacles (its raise sweeps cost what they save: 1.4x slower than cold), ending a sweep where its
changes die out (no fewer ops).

**Warm start.** ``init`` is a previous result for the same goal. A cell's value depends only on neighbours
with smaller or, after rounding, equal values, so where cells became blocked every old value below the
smallest old value ``t`` among them is still exact, and the cells at ``t`` or above restart from ``inf``.
Cells that became free start from ``inf``. Every value is then exact or ``inf``, an upper bound, and
sweeping down gives the new field. A map whose ``init`` is not 0 exactly on its goal cells (a new goal, or
all ``inf``) restarts cold; a map with nothing to update costs nothing. The saving depends on where the map
changed: after 5 random new obstacle cells in every map about a cold solve, 2x faster when only 8 of 64
maps changed, 15-30x when none did.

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

from sea_torchrl.backend import check_backend, kernel_threads, use_kernel

#: Finite stand-in for infinity inside the sweeps: ``_BIG - _BIG = 0`` where ``inf - inf`` is NaN, and
#: ``_BIG + 1 == _BIG`` in float32, so blocked and unreached cells stay exactly ``_BIG``.
_BIG = 1e30
#: ``_BIG * _TO_INF`` overflows float32 to ``inf``; a power of two, so distances scale back exactly.
_TO_INF = 2.0**30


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
            or, on a CPU, the compiled loop of :mod:`~sea_torchrl.planning.fmm_kernel`, which computes the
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
    free = traversible | goal_mask
    field, reached = _start_field(free, goal_mask, init)
    # Unreached free cells next to reached ones may be lowered (cold: the goal's neighbours). Maps with none
    # keep their field; the others need sweeping only around their unreached free cells.
    seeds = free & ~reached & _cross(reached)
    work = _any_per_map(seeds)
    if not bool(work.any()):
        return field
    maps = slice(None) if bool(work.all()) else work.nonzero().flatten()
    rows, cols = slice(None), slice(None)
    if bbox:
        # One more cell each side: the reached neighbours the sweeps read.
        r0, r1, c0, c1 = _bounding_box((free & ~reached)[maps])
        rows, cols = slice(max(r0 - 1, 0), r1 + 1), slice(max(c0 - 1, 0), c1 + 1)
    if kernel:
        from sea_torchrl.planning.fmm_kernel import solve_box  # noqa: PLC0415 - numba loads slowly

        kernel_threads()
        n, h, w = field.shape
        index = torch.arange(n) if isinstance(maps, slice) else maps
        box = (*rows.indices(h)[:2], *cols.indices(w)[:2])  # the slices' bounds, clipped to the maps
        solve_box(field.numpy(), free.numpy(), goal_mask.numpy(), index.numpy(), *box,
                  seeds[maps, rows, cols].any(0).numpy(), -1 if max_sweeps is None else max_sweeps, tol,
                  max(1, min(torch.get_num_threads(), len(index) // 8)))  # chunks of >= 8 maps
        return field
    sweeper = _Sweeper(free[maps, rows, cols], goal_mask[maps, rows, cols], field[maps, rows, cols], tol)
    sweeper.solve(seeds[maps, rows, cols].any(0), max_sweeps)
    field[maps, rows, cols] = sweeper.distances()
    return field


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
    """A batch's field ``(H + 2, W + 2, N)``, padded by one ``_BIG`` cell, and its diagonal sweeps.

    Diagonal ``k`` of family 0 holds the padded cells with ``row + col = k``; of family 1, those with
    ``col - row + H + 1 = k``. Interior cells lie on ``k = 2 .. H + W`` in both, and diagonals ``k`` and
    ``H + W + 2 - k`` are equally long.
    """

    def __init__(self, free: torch.Tensor, goal: torch.Tensor, field: torch.Tensor, tol: float):
        n, h, w = free.shape
        dev = free.device
        self.h, self.w, self.n, self.tol = h, w, n, tol
        free, goal, field = free.permute(1, 2, 0), goal.permute(1, 2, 0), field.permute(1, 2, 0)
        self.u = torch.full((h + 2, w + 2, n), _BIG, device=dev)
        self.u[1:-1, 1:-1] = field.clamp_max(_BIG)
        # Added to every update: 0 where it applies, _BIG on goal and blocked cells, which keeps them.
        self.p = torch.full_like(self.u, _BIG)
        self.p[1:-1, 1:-1].copy_(goal | ~free).mul_(_BIG)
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
        """(N, H, W) float32 view of the field, ``inf`` where ``_BIG``."""
        # A 2-D transpose of the whole buffer, then the crop: 5x faster than copying the permuted crop.
        d = self.u.view(-1, self.n).t().contiguous()
        # Scaling by 2^30 and back is exact for distances and overflows _BIG to inf: 3x faster than a where.
        d.mul_(_TO_INF).div_(_TO_INF)
        return d.view(self.n, self.h + 2, self.w + 2)[:, 1:-1, 1:-1]
