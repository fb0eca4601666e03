"""The viewpoint segmentation noise's CPU kernel: the twin of ``sim/_viewpoint_noise.py``'s torch ops
(``sim.viewpoint_noise`` in :data:`sea_torchrl.twins.TWINS`), the same numbers in one pass per frame.

A thread takes whole frames. Per frame it hashes the field's grid nodes (normals and wrong-class words) and
interpolates the normals along the columns once; then, per row, it reads range and incidence from the depth
rows above, at and below (the arithmetic of :func:`sea_torchrl.camera.view_geometry`, operation by
operation in float32), thresholds the field, hashes each pixel's word (depth noise, bleed byte, missing draw)
and writes the misread labels and the noisy depth; then it bleeds the frame (the uniform model's
:func:`~sea_torchrl.sim._segmentation_kernel.bleed_frame`) and leaves the missing pixels void.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import numba
import numpy as np
import torch

from sea_torchrl.backend import kernel_threads
from sea_torchrl.camera import Camera, pixel_ray_slopes, ray_lengths
from sea_torchrl.sim._noise_tables import (
    GOLDEN,
    LOOKALIKE_SHIFT,
    MISSING_SHIFT,
    MIX1,
    MIX2,
    NEAR_M,
    NORMAL_QUANTILES,
    NORMAL_SHIFT,
    SHIFTS,
    SIMILAR_COUNT,
    SIMILAR_TABLE,
    STREAM_CLASS,
    STREAM_FIELD,
    STREAM_PIXEL,
    STREAM_SIDE,
    ViewpointKnobs,
    WorldFrames,
    blob_weights,
)
from sea_torchrl.sim._segmentation_kernel import bleed_frame

_U = np.uint64
_GOLDEN, _MIX1, _MIX2 = (_U(word % 2**64) for word in (GOLDEN, MIX1, MIX2))
_S0, _S1, _S2 = (_U(shift) for shift in SHIFTS)
_SIMILAR, _SIMILAR_COUNT = SIMILAR_TABLE.numpy(), SIMILAR_COUNT.numpy()


class _ViewArrays(NamedTuple):
    """The arrays of one call of :func:`_noisy_frames` (n frames of h x w pixels)."""

    depth: np.ndarray  # (n, h, w) float32 exact depth, metres
    semantic: np.ndarray  # (n, h, w) uint8 exact labels
    keys: np.ndarray  # (n,) uint64 frame keys
    slope_col: np.ndarray  # (w,) float32 left / forward slope of each column's ray
    slope_row: np.ndarray  # (h,) float32 up / forward slope of each row's ray
    ray: np.ndarray  # (h, w) float32 length of each pixel's ray (camera.ray_lengths)
    col_first: np.ndarray  # (w,) int64 field node before each column (BlobWeights of the columns)
    col_before: np.ndarray  # (w,) float32
    col_after: np.ndarray  # (w,) float32
    col_nearest: np.ndarray  # (w,) int64
    row_first: np.ndarray  # (h,) int64 (BlobWeights of the rows)
    row_before: np.ndarray  # (h,) float32
    row_after: np.ndarray  # (h,) float32
    row_nearest: np.ndarray  # (h,) int64
    normals: np.ndarray  # (4096,) float32 NORMAL_QUANTILES
    similar: np.ndarray  # (41, G) int64 SIMILAR_TABLE
    similar_count: np.ndarray  # (41,) int64 SIMILAR_COUNT
    world_pose: np.ndarray  # (n, 4) float32 WorldFrames.pose (zeros when the field is not persistent)
    world_keys: np.ndarray  # (n, 2) uint64 WorldFrames.keys
    depth_out: np.ndarray  # (n, h, w) float32, written where depth noise is on
    labels_out: np.ndarray  # (n, h, w) uint8, written


class _ViewScalars(NamedTuple):
    """The scalars of one call of :func:`_noisy_frames` (see ViewpointKnobs; float32 where the twins
    compute in float32)."""

    misread: bool
    z_near: np.float32
    slope_range: np.float32
    slope_oblique: np.float32
    lookalike_max: np.int64
    use_bleed: bool
    coin_max: np.uint8  # largest byte that bleeds
    missing_max: np.int64
    depth_scale: np.float32
    max_depth: np.float32
    step_col: np.float32  # slope step per column, 1 / fx
    step_row: np.float32  # 1 / fy
    row_nodes: np.int64
    col_nodes: np.int64
    world_weight: np.float32  # 0: the field is the frame's alone
    frame_weight: np.float32
    patch_inv: np.float32


def viewpoint_noise_kernel(
    depth: torch.Tensor, semantic: torch.Tensor, camera: Camera, keys: torch.Tensor, knobs: ViewpointKnobs,
    world: WorldFrames | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy ``(depth, semantic)`` of exact CPU frames: the same arguments and numbers as
    ``_viewpoint_noise.viewpoint_noise_torch``."""
    n, h, w = semantic.shape
    use_bleed = knobs.bleed_threshold > 0
    use_depth = knobs.depth_scale > 0
    if not (knobs.misread or use_bleed or knobs.missing_max > 0 or use_depth):
        return depth, semantic
    rows, cols = blob_weights(h, knobs.blob), blob_weights(w, knobs.blob)
    slope_col, slope_row, ray = _camera_tables(dataclasses.astuple(camera))
    depth_out = torch.empty_like(depth) if use_depth else depth
    labels_out = torch.empty_like(semantic)
    persistent = knobs.misread and knobs.world_weight > 0
    if persistent:
        world_pose = world.pose.contiguous().numpy()
        world_keys = world.keys.contiguous().numpy().view(np.uint64)
    else:
        world_pose, world_keys = np.zeros((n, 4), np.float32), np.zeros((n, 2), np.uint64)
    arrays = _ViewArrays(
        depth[:, 0].contiguous().numpy(), semantic.contiguous().numpy(), keys.numpy().view(np.uint64),
        slope_col, slope_row, ray, cols.first, cols.before, cols.after, cols.nearest,
        rows.first, rows.before, rows.after, rows.nearest, NORMAL_QUANTILES, _SIMILAR, _SIMILAR_COUNT,
        world_pose, world_keys, depth_out[:, 0].numpy(), labels_out.numpy(),
    )
    f32 = np.float32
    scalars = _ViewScalars(
        knobs.misread, f32(knobs.z_near), f32(knobs.slope_range), f32(knobs.slope_oblique),
        np.int64(knobs.lookalike_max), use_bleed, np.uint8(max(knobs.bleed_threshold, 1) - 1),
        np.int64(knobs.missing_max), f32(knobs.depth_scale), f32(knobs.max_depth), f32(1.0 / camera.fx),
        f32(1.0 / camera.fy), np.int64(rows.nodes), np.int64(cols.nodes),
        f32(knobs.world_weight if persistent else 0.0), f32(knobs.frame_weight), f32(knobs.patch_inv),
    )
    kernel_threads()
    _noisy_frames(arrays, scalars)
    return depth_out, labels_out


@functools.lru_cache(maxsize=16)
def _camera_tables(camera_fields: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's column and row ray slopes (w,), (h,) and ray lengths (h, w), float32, as torch computes
    them for ``view_geometry``, once per camera."""
    camera = Camera(*camera_fields)
    slope_col, slope_row = pixel_ray_slopes(camera)
    return slope_col.numpy(), slope_row.numpy(), ray_lengths(camera).numpy()


@numba.njit(cache=True, inline="always")
def _mix(x):  # pragma: no cover - compiled; tested against the torch ops (TWINS)
    """splitmix64's output mix of a uint64."""
    x = (x ^ (x >> _S0)) * _MIX1
    x = (x ^ (x >> _S1)) * _MIX2
    return x ^ (x >> _S2)


@numba.njit(cache=True, inline="always")
def _hash(key, counter):  # pragma: no cover - compiled; tested as above
    """``mix(key + (counter + 1) * GOLDEN)`` on uint64."""
    return _mix(key + (_U(counter) + _U(1)) * _GOLDEN)


@numba.njit(cache=True, inline="always")
def _wrong_class(label, word, similar, similar_count, lookalike_max):  # pragma: no cover - compiled
    """The class a misread pixel of class ``label`` (1..40) takes under its node's ``word``."""
    pick = np.int64(word & _U(0xFFFF))
    count = similar_count[label]
    if np.int64((word >> _U(LOOKALIKE_SHIFT)) & _U(0xFFFFFF)) < lookalike_max and count > 0:
        return np.uint8(similar[label, (pick * count) >> 16])
    return np.uint8((np.int64(label) + ((pick * 39) >> 16)) % 40 + 1)


@numba.njit(cache=True, inline="always")
def _slope_derivative(z, before, after, has_before, has_after, step):  # pragma: no cover - compiled
    """``dz / d(slope)`` from the neighbours before and after (used where they exist and read > 0)."""
    valid_before = has_before and before > 0
    valid_after = has_after and after > 0
    zb = before if valid_before else z
    za = after if valid_after else z
    pixels = np.float32(valid_before) + np.float32(valid_after)
    return (zb - za) / max(pixels * step, step)


@numba.njit(parallel=True, cache=True, nogil=True)
def _noisy_frames(a, s):  # pragma: no cover - compiled; tested against the torch ops (TWINS)
    """Noisy frames of the :class:`_ViewArrays` ``a`` into ``a.depth_out`` and ``a.labels_out``, with the
    :class:`_ViewScalars` ``s``."""
    # Unpacked first: numba 0.68 drops stores into a tuple's array field (a.x[i] = v) inside prange.
    (depths, semantic, keys, slope_col, slope_row, ray, col_first, col_before, col_after, col_nearest,
     row_first, row_before, row_after, row_nearest, normals, similar, similar_count, world_pose,
     world_keys, depth_out, labels_out) = a
    (misread, z_near, slope_range, slope_oblique, lookalike_max, use_bleed, coin_max, missing_max,
     depth_scale, max_depth, step_col, step_row, row_nodes, col_nodes, world_weight, frame_weight,
     patch_inv) = s
    n, h, w = semantic.shape
    one, zero = np.float32(1.0), np.float32(0.0)
    use_depth = depth_scale > zero
    use_pixels = use_bleed or missing_max > 0 or use_depth
    geometry = misread or use_depth
    persistent = world_weight > zero
    for i in numba.prange(n):
        key = keys[i]
        px, py, cs, sn = world_pose[i, 0], world_pose[i, 1], world_pose[i, 2], world_pose[i, 3]
        world_field_key, world_class_key = world_keys[i, 0], world_keys[i, 1]
        depth, labels, out = depths[i], semantic[i], labels_out[i].ravel()
        along = np.empty((row_nodes, w), np.float32)
        words = np.empty((row_nodes, col_nodes), np.uint64)
        if misread:
            field_key, class_key = _hash(key, STREAM_FIELD), _hash(key, STREAM_CLASS)
            normal = np.empty((row_nodes, col_nodes), np.float32)
            for row in range(row_nodes):
                for col in range(col_nodes):
                    node = row * col_nodes + col
                    normal[row, col] = normals[_hash(field_key, node) >> _U(NORMAL_SHIFT)]
                    words[row, col] = _hash(class_key, node)
                for c in range(w):
                    j = col_first[c]
                    along[row, c] = normal[row, j] * col_before[c] + normal[row, j + 1] * col_after[c]
        pixel_key, side = _hash(key, STREAM_PIXEL), np.int64(_hash(key, STREAM_SIDE) & _U(3))
        first = np.empty(h * w, np.uint8) if use_bleed else out
        coins = np.empty(h * w, np.uint8)
        missing = np.empty(h * w, np.bool_)
        noisy_depth = depth_out[i]
        for r in range(h):
            up, down = max(r - 1, 0), min(r + 1, h - 1)
            i0, i1 = row_first[r], row_first[r] + 1
            wb, wa, node_row = row_before[r], row_after[r], row_nearest[r]
            b = slope_row[r]
            for c in range(w):
                z = depth[r, c]
                distance = cos = zero
                if geometry and z > zero:
                    left, right = max(c - 1, 0), min(c + 1, w - 1)
                    p = _slope_derivative(z, depth[r, left], depth[r, right], c > 0, c < w - 1, step_col)
                    q = _slope_derivative(z, depth[up, c], depth[down, c], r > 0, r < h - 1, step_row)
                    t = (z + p * slope_col[c]) + q * b
                    norm = np.sqrt((t * t + p * p) + q * q)
                    cos = min(z / max(norm * ray[r, c], np.float32(1e-12)), one)
                    distance = z * ray[r, c]
                label = labels[r, c]
                if misread and label > 0:
                    field = along[i0, c] * wb + along[i1, c] * wa
                    class_word = words[node_row, col_nearest[c]]
                    if persistent:  # the world patch the ray hits (WorldFrames), camera_to_world's order
                        lateral = z * slope_col[c]
                        ix = np.int64(np.floor(((px + cs * z) - sn * lateral) * patch_inv))
                        iy = np.int64(np.floor(((py + sn * z) + cs * lateral) * patch_inv))
                        patch = _hash(_hash(world_field_key, ix), iy)
                        field = normals[patch >> _U(NORMAL_SHIFT)] * world_weight + field * frame_weight
                        class_word = _hash(_hash(world_class_key, ix), iy)
                    threshold = ((distance - np.float32(NEAR_M)) * slope_range + z_near) + (
                        (one - cos) * slope_oblique)
                    if field < threshold:
                        label = _wrong_class(label, class_word, similar, similar_count, lookalike_max)
                k = r * w + c
                first[k] = label
                if use_pixels:
                    word = _hash(pixel_key, k)
                    coins[k] = np.uint8(word & _U(0xFF))
                    missing[k] = np.int64((word >> _U(MISSING_SHIFT)) & _U(0xFFFFFF)) < missing_max
                    if use_depth:
                        factor = max((distance * depth_scale) * normals[word >> _U(NORMAL_SHIFT)] + one, zero)
                        noisy = factor * z
                        noisy_depth[r, c] = zero if noisy > max_depth else noisy
        if use_bleed:
            bleed_frame(first, out, coins, side, w, coin_max)
        if missing_max > 0:
            for k in range(h * w):
                if missing[k]:
                    out[k] = 0
