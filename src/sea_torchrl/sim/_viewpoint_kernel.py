"""The viewpoint segmentation noise's CPU kernel: the twin of ``sim/_viewpoint_noise.py``'s torch ops
(``sim.viewpoint_noise`` in :data:`sea_torchrl.twins.TWINS`), the same numbers in one pass per frame.

A thread takes whole frames. Per frame it hashes the field's grid nodes (normals and wrong-class words) and
interpolates the normals along the columns once, and where the field is persistent finds the world patch of
every pixel and hashes each patch once; then, per row, it reads range and incidence from the depth rows
above, at and below (the arithmetic of :func:`sea_torchrl.camera.view_geometry`, operation by operation in
float32), thresholds the field, hashes each pixel's word (depth noise, bleed byte, missing draw) and writes
the misread labels and the noisy depth; then it bleeds the frame (the uniform model's
:func:`~sea_torchrl.sim._segmentation_kernel.bleed_frame`) and leaves the missing pixels void. The row loops
are branch-free where they can be, so that the compiler vectorises them.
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
from sea_torchrl.camera_kernel import view_geometry_row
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
# int32 (the wrong-class loop's arithmetic is 32-bit, which vectorises better on AVX2), the table flat.
_SIMILAR = SIMILAR_TABLE.to(torch.int32).view(-1).numpy()
_SIMILAR_COUNT = SIMILAR_COUNT.to(torch.int32).numpy()
_SIMILAR_WIDTH = SIMILAR_TABLE.shape[1]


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
    similar: np.ndarray  # (41 * G,) int32 SIMILAR_TABLE, flat
    similar_count: np.ndarray  # (41,) int32 SIMILAR_COUNT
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
def _class_draw(word, lookalike_max):  # pragma: no cover - compiled; tested as above
    """What a class word decides: which class (its 16-bit pick, int32) and whether a look-alike."""
    return np.int32(word & _U(0xFFFF)), np.int64((word >> _U(LOOKALIKE_SHIFT)) & _U(0xFFFFFF)) < lookalike_max


@numba.njit(cache=True, inline="always")
def _wrong_class(label, pick, look, similar, similar_count):  # pragma: no cover - compiled; tested as above
    """The class a misread pixel of class ``label`` (0..40) takes under its node's draw ``(pick, look)``
    (:func:`_class_draw`), branch-free: a label without look-alikes reads its table row's first entry,
    itself, and takes the other class."""
    label = np.int32(label)
    count = similar_count[label]
    lookalike = similar[label * np.int32(_SIMILAR_WIDTH) + ((pick * count) >> 16)]
    # (label + shift) % 40 + 1 for label + shift < 80, without a division.
    shifted = label + ((pick * np.int32(39)) >> 16)
    other = shifted - np.int32(40) * np.int32(shifted >= 40) + 1
    return np.uint8(lookalike if look & (count > 0) else other)


@numba.njit(cache=True, inline="always")
def _patch(field_key, class_key, ix, iy):  # pragma: no cover - compiled; tested as above
    """The field normal's word and the class word of world patch ``(ix, iy)`` (patch indices)."""
    ix, iy = np.int64(ix), np.int64(iy)
    return _hash(_hash(field_key, ix), iy), _hash(_hash(class_key, ix), iy)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _world_patches(  # pragma: no cover - compiled; tested against the torch ops (TWINS)
    depth, slope_col, px, py, cs, sn, patch_inv, field_key, class_key, normals, lookalike_max
):
    """The world patch of every pixel of one frame (:class:`WorldFrames`) and the patches' numbers, each
    patch hashed once.

    Args:
        depth: (h, w) float32 exact depth, metres; slope_col: (w,) float32 the columns' left slopes.
        px, py, cs, sn: float32 the camera's position (metres) and the cosine and sine of its heading.
        patch_inv: float32 patches per metre; field_key, class_key: uint64 the episode's world keys.
        normals: (4096,) float32 NORMAL_QUANTILES; lookalike_max: int64 (ViewpointKnobs).

    Returns:
        ``(cell, normal, pick, look)``: (h * w,) int32 each pixel's entry in the tables, and per entry the
        patch's float32 field normal and its class word's draw (:func:`_class_draw`). The tables span the
        box of patches the frame sees (a few hundred are seen, the box holds some thousands at 0.25 m
        patches and 5 m range); where the box holds more entries than the frame has pixels (tiny patches),
        one entry per pixel.
    """
    h, w = depth.shape
    m = h * w
    xs, ys = np.empty(m, np.int32), np.empty(m, np.int32)
    for r in range(h):  # int32: float32 -> int64 does not vectorise without AVX-512
        for c in range(w):
            z = depth[r, c]
            lateral = z * slope_col[c]
            xs[r * w + c] = np.int32(np.floor(((px + cs * z) - sn * lateral) * patch_inv))
            ys[r * w + c] = np.int32(np.floor(((py + sn * z) + cs * lateral) * patch_inv))
    x0, y0 = xs.min(), ys.min()
    span_x, span_y = np.int64(xs.max()) - x0 + 1, np.int64(ys.max()) - y0 + 1
    cell = np.empty(m, np.int32)
    boxed = span_x * span_y <= m
    entries = span_x * span_y if boxed else m
    normal, pick = np.empty(entries, np.float32), np.empty(entries, np.int32)
    look = np.empty(entries, np.bool_)
    if not boxed:
        for k in range(m):
            cell[k] = k
            f, word = _patch(field_key, class_key, xs[k], ys[k])
            normal[k] = normals[f >> _U(NORMAL_SHIFT)]
            pick[k], look[k] = _class_draw(word, lookalike_max)
        return cell, normal, pick, look
    for k in range(m):
        cell[k] = (xs[k] - x0) * span_y + (ys[k] - y0)
    seen = np.zeros(entries, np.bool_)
    for k in range(m):
        seen[cell[k]] = True
    for a in range(span_x):
        for b in range(span_y):
            t = a * span_y + b
            if seen[t]:
                f, word = _patch(field_key, class_key, x0 + a, y0 + b)
                normal[t] = normals[f >> _U(NORMAL_SHIFT)]
                pick[t], look[t] = _class_draw(word, lookalike_max)
    return cell, normal, pick, look


# error_model="numpy": the geometry's divisions (by numbers >= a positive floor) skip Python's zero-division
# check, a branch per division that keeps the rows' loops from vectorising.
@numba.njit(parallel=True, cache=True, nogil=True, error_model="numpy")
def _noisy_frames(a, s):  # pragma: no cover - compiled; tested against the torch ops (TWINS)
    """Noisy frames of the :class:`_ViewArrays` ``a`` into ``a.depth_out`` and ``a.labels_out``, with the
    :class:`_ViewScalars` ``s``.

    A thread takes whole frames. Per frame: the blob field's grid nodes, and where the field is persistent
    the world patch of every pixel, each patch hashed once (:func:`_world_patches`). Then per row, in
    branch-free loops: the range and incidence (:func:`~sea_torchrl.camera_kernel.view_geometry_row`),
    the misread threshold and field, every pixel's wrong class then a select, the pixels' words (the
    compiler vectorises all but the 64-bit hashes). Last the bleed and the missing pixels.
    """
    # Unpacked first: numba 0.68 drops stores into a tuple's array field (a.x[i] = v) inside prange.
    (depths, semantic, keys, slope_col, slope_row, ray, col_first, col_before, col_after, col_nearest,
     row_first, row_before, row_after, row_nearest, normals, similar, similar_count, world_pose,
     world_keys, depth_out, labels_out) = a
    (misread, z_near, slope_range, slope_oblique, lookalike_max, use_bleed, coin_max, missing_max,
     depth_scale, max_depth, step_col, step_row, row_nodes, col_nodes, world_weight, frame_weight,
     patch_inv) = s
    n, h, w = semantic.shape
    one, zero, near_m = np.float32(1.0), np.float32(0.0), np.float32(NEAR_M)
    use_depth = depth_scale > zero
    use_pixels = use_bleed or missing_max > 0 or use_depth
    geometry = misread or use_depth
    persistent = world_weight > zero
    no_cell, no_normal, no_pick, no_look = (np.empty(0, np.int32), np.empty(0, np.float32),
                                            np.empty(0, np.int32), np.empty(0, np.bool_))
    for i in numba.prange(n):
        key = keys[i]
        px, py, cs, sn = world_pose[i, 0], world_pose[i, 1], world_pose[i, 2], world_pose[i, 3]
        world_field_key, world_class_key = world_keys[i, 0], world_keys[i, 1]
        depth, labels, out, noisy_depth = depths[i], semantic[i], labels_out[i].ravel(), depth_out[i]
        along = np.empty((row_nodes, w), np.float32)
        node_pick = np.empty((row_nodes, col_nodes), np.int32)
        node_look = np.empty((row_nodes, col_nodes), np.bool_)
        if misread:
            field_key, class_key = _hash(key, STREAM_FIELD), _hash(key, STREAM_CLASS)
            normal = np.empty((row_nodes, col_nodes), np.float32)
            for row in range(row_nodes):
                for col in range(col_nodes):
                    node = row * col_nodes + col
                    normal[row, col] = normals[_hash(field_key, node) >> _U(NORMAL_SHIFT)]
                    draw = _class_draw(_hash(class_key, node), lookalike_max)
                    node_pick[row, col], node_look[row, col] = draw
                for c in range(w):
                    j = col_first[c]
                    along[row, c] = normal[row, j] * col_before[c] + normal[row, j + 1] * col_after[c]
        pixel_key, side = _hash(key, STREAM_PIXEL), np.int64(_hash(key, STREAM_SIDE) & _U(3))
        first = np.empty(h * w, np.uint8) if use_bleed else out
        coins = np.empty(h * w, np.uint8)
        missing = np.empty(h * w, np.bool_)
        distance, cos = np.zeros(w, np.float32), np.zeros(w, np.float32)
        field, threshold = np.empty(w, np.float32), np.empty(w, np.float32)
        row_pick, row_look = np.empty(w, np.int32), np.empty(w, np.bool_)
        if persistent:
            world_cell, world_normal, world_pick, world_look = _world_patches(
                depth, slope_col, px, py, cs, sn, patch_inv, world_field_key, world_class_key, normals,
                lookalike_max)
        else:
            world_cell, world_normal, world_pick, world_look = no_cell, no_normal, no_pick, no_look
        for r in range(h):
            if geometry:
                view_geometry_row(depth, r, slope_col, slope_row, ray, step_col, step_row, distance, cos)
            base = r * w
            if misread:
                i0, i1 = row_first[r], row_first[r] + 1
                wb, wa, node_row = row_before[r], row_after[r], row_nearest[r]
                for c in range(w):
                    field[c] = along[i0, c] * wb + along[i1, c] * wa
                    threshold[c] = ((distance[c] - near_m) * slope_range + z_near) + (
                        (one - cos[c]) * slope_oblique)
                if persistent:  # the world patch's normal mixed in, and its class draw
                    for c in range(w):
                        entry = world_cell[base + c]
                        field[c] = world_normal[entry] * world_weight + field[c] * frame_weight
                        row_pick[c], row_look[c] = world_pick[entry], world_look[entry]
                else:  # the class draw of each pixel's nearest node
                    for c in range(w):
                        j = col_nearest[c]
                        row_pick[c], row_look[c] = node_pick[node_row, j], node_look[node_row, j]
                here, misread_row = labels[r], first[base : base + w]
                for c in range(w):  # every pixel's wrong class, then a select: no branch to mispredict
                    label = here[c]
                    wrong = _wrong_class(label, row_pick[c], row_look[c], similar, similar_count)
                    misread_row[c] = wrong if (label > 0) & (field[c] < threshold[c]) else label
            else:
                first[base : base + w] = labels[r]
            if use_pixels:
                for c in range(w):
                    word = _hash(pixel_key, base + c)
                    coins[base + c] = np.uint8(word & _U(0xFF))
                    missing[base + c] = np.int64((word >> _U(MISSING_SHIFT)) & _U(0xFFFFFF)) < missing_max
                    if use_depth:
                        eps = normals[word >> _U(NORMAL_SHIFT)]
                        noisy = max((distance[c] * depth_scale) * eps + one, zero) * depth[r, c]
                        noisy_depth[r, c] = zero if noisy > max_depth else noisy
        if use_bleed:
            bleed_frame(first, out, coins, side, w, coin_max)
        if missing_max > 0:
            for k in range(h * w):
                if missing[k]:
                    out[k] = 0
