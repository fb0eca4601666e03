"""The viewpoint-dependent segmentation noise in torch ops (any device): the reference body of the twin
``sim.viewpoint_noise`` (:data:`sea_torchrl.twins.TWINS`), whose CPU kernel is ``sim/_viewpoint_kernel.py``.

:func:`viewpoint_noise_torch` turns one batch of exact frames into noisy ones, every random number a hash of
the frame's key (:func:`frame_keys`, from the episode seed and the step) and a counter, so that a frame's
noise does not depend on the other frames of its batch. In order:

1. *misread*: the smooth standard-normal field of :func:`blob_field` (independent normals on a grid of
   nodes ``blob`` pixels apart, interpolated bilinearly with normalised weights), mixed with the normal of
   the pixel's world patch where the model is persistent (:func:`world_patches`), is below the probit of
   the pixel's misread probability, which rises with range and obliquity (:func:`misread_threshold`, from
   :func:`sea_torchrl.camera.view_geometry` of the exact depth): the pixel (if labelled) takes its nearest
   node's wrong class (:func:`wrong_classes`; its world patch's where persistent), a look-alike of its own
   class with probability ``lookalike_max / 2**24`` where it has one, else any other class;
2. *bleed*: a pixel takes its neighbour's label on the frame's side where its byte is below the threshold;
3. *missing*: a pixel is left void where its 24-bit draw is below ``missing_max``;
4. *depth*: ``depth * max(0, 1 + depth_scale * range * eps)``, eps standard normal; past ``max_depth``, 0.

Use it through :func:`sea_torchrl.sim.segmentation.corrupt_observation`; the model and its knobs are in
``docs/rendering.md``.
"""

from __future__ import annotations

import torch

from sea_torchrl.camera import Camera, pixel_ray_slopes, view_geometry
from sea_torchrl.categories import NUM_CLASSES
from sea_torchrl.sim._noise_tables import (
    GOLDEN,
    LOOKALIKE_SHIFT,
    MISSING_SHIFT,
    MIX1,
    MIX2,
    NEAR_M,
    NORMAL_QUANTILES_TORCH,
    NORMAL_SHIFT,
    SHIFTS,
    SIMILAR_COUNT,
    SIMILAR_TABLE,
    STREAM_CLASS,
    STREAM_FIELD,
    STREAM_PIXEL,
    STREAM_SIDE,
    STREAM_WORLD_CLASS,
    STREAM_WORLD_FIELD,
    ViewpointKnobs,
    WorldFrames,
    blob_weights,
)


def mix(x: torch.Tensor) -> torch.Tensor:
    """splitmix64's output mix of int64 words (wrapping arithmetic, logical shifts), as a new tensor."""
    for i, shift in enumerate(SHIFTS):
        x = x ^ ((x >> shift) & ((1 << (64 - shift)) - 1))
        if i < 2:
            x = x * (MIX1, MIX2)[i]
    return x


def counter_hash(key: torch.Tensor, counter: torch.Tensor | int) -> torch.Tensor:
    """``mix(key + (counter + 1) * GOLDEN)``: the ``counter``-th word of splitmix64 seeded with ``key``
    (int64 tensors that broadcast, or an int counter)."""
    step = (counter + 1) * GOLDEN
    if isinstance(step, int):  # a Python int does not wrap: reduce it to its int64 word
        step = (step + 2**63) % 2**64 - 2**63
    return mix(key + step)


def frame_keys(episode_seed: torch.Tensor, step: torch.Tensor) -> torch.Tensor:
    """(N,) int64 key of each frame: the hash of its env's episode seed and its step in the episode."""
    return counter_hash(mix(episode_seed), step)


def world_frames(episode_seed: torch.Tensor, pose: torch.Tensor) -> WorldFrames:
    """The :class:`WorldFrames` of frames taken at ``pose`` (n, 3) ``(x, y, theta)`` (metres, radians) in
    the episodes of ``episode_seed`` (n,) int64: the world keys depend on the episode only."""
    pose = pose.to(torch.float32)
    episode = mix(episode_seed)
    keys = torch.stack([counter_hash(episode, s) for s in (STREAM_WORLD_FIELD, STREAM_WORLD_CLASS)], 1)
    terms = torch.stack((pose[:, 0], pose[:, 1], torch.cos(pose[:, 2]), torch.sin(pose[:, 2])), 1)
    return WorldFrames(terms, keys)


def viewpoint_noise_torch(
    depth: torch.Tensor, semantic: torch.Tensor, camera: Camera, keys: torch.Tensor, knobs: ViewpointKnobs,
    world: WorldFrames | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Noisy ``(depth, semantic)`` of exact frames (see the module docstring).

    Args:
        depth: (n, 1, h, w) float32 exact forward depth, metres, 0 = no reading; ``h, w`` the camera's.
        semantic: (n, h, w) uint8 exact labels.
        camera: the intrinsics of the frames.
        keys: (n,) int64 frame keys (:func:`frame_keys`).
        knobs: the model's knobs.
        world: where the frames were taken (:func:`world_frames`); read where ``knobs.world_weight > 0``.

    Returns:
        ``(depth, semantic)``: new tensors where a stage changes them, the inputs otherwise.
    """
    n, h, w = semantic.shape
    labels = semantic
    need_geometry = knobs.misread or knobs.depth_scale > 0
    distance, cos = view_geometry(depth, camera) if need_geometry else (None, None)
    if knobs.misread:
        field = blob_field(keys, h, w, knobs.blob)
        if knobs.world_weight > 0:
            normal, words = world_patches(depth, camera, world, knobs.patch_inv)
            field = normal.mul_(knobs.world_weight).add_(field * knobs.frame_weight)
            wrong_class = wrong_class_rule(semantic.long(), words, knobs.lookalike_max)
        else:
            wrong_class = wrong_classes(semantic, keys, knobs.blob, knobs.lookalike_max)
        wrong = field < misread_threshold(distance, cos, knobs)
        labels = torch.where(wrong & (semantic > 0), wrong_class, semantic)
    if knobs.bleed_threshold == 0 and knobs.missing_max == 0 and knobs.depth_scale == 0:
        return depth, labels
    pixel_keys = counter_hash(keys, STREAM_PIXEL)
    bits = counter_hash(pixel_keys[:, None], torch.arange(h * w, device=keys.device)).view(n, h, w)
    if knobs.bleed_threshold > 0:
        side = counter_hash(keys, STREAM_SIDE) & 3
        coins = None if knobs.bleed_threshold >= 256 else (bits & 0xFF).to(torch.uint8)
        labels = bleed_labels(labels, side, coins, knobs.bleed_threshold)
    if knobs.missing_max > 0:
        missing = ((bits >> MISSING_SHIFT) & 0xFFFFFF) < knobs.missing_max
        labels = labels.masked_fill(missing, 0)
    if knobs.depth_scale > 0:
        eps = NORMAL_QUANTILES_TORCH.to(keys.device)[(bits >> NORMAL_SHIFT) & 0xFFF]
        noisy = (distance * knobs.depth_scale).mul_(eps).add_(1.0).clamp_(min=0.0).mul_(depth[:, 0])
        depth = noisy.masked_fill_(noisy > knobs.max_depth, 0.0)[:, None]
    return depth, labels


def blob_field(keys: torch.Tensor, h: int, w: int, blob: int) -> torch.Tensor:
    """(n, h, w) float32 standard-normal field of each frame: the normals of a grid of nodes ``blob``
    pixels apart (:func:`~sea_torchrl.sim._noise_tables.blob_weights`), interpolated along columns, then
    rows."""
    dev = keys.device
    rows, cols = (blob_weights(size, blob) for size in (h, w))
    nodes = torch.arange(rows.nodes * cols.nodes, device=dev)
    words = counter_hash(counter_hash(keys, STREAM_FIELD)[:, None], nodes)
    normal = NORMAL_QUANTILES_TORCH.to(dev)[(words >> NORMAL_SHIFT) & 0xFFF].view(-1, rows.nodes, cols.nodes)
    first, before, after = (torch.tensor(a, device=dev) for a in (cols.first, cols.before, cols.after))
    along = normal[:, :, first] * before + normal[:, :, first + 1] * after  # (n, row nodes, w)
    first, before, after = (torch.tensor(a, device=dev) for a in (rows.first, rows.before, rows.after))
    return along[:, first] * before[:, None] + along[:, first + 1] * after[:, None]


def world_patches(
    depth: torch.Tensor, camera: Camera, world: WorldFrames, patch_inv: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The standard normal (n, h, w) float32 and the class word (n, h, w) int64 of the world patch each
    pixel's exact depth hits (:class:`WorldFrames`): the same numbers in every frame of the episode that
    sees the patch, whatever the pose."""
    left, _ = pixel_ray_slopes(camera, device=depth.device)
    forward = depth[:, 0]
    lateral = forward * left
    px, py, cos, sin = (t[:, None, None] for t in world.pose.unbind(1))
    x = (px + cos * forward) - sin * lateral
    y = (py + sin * forward) + cos * lateral
    ix, iy = (torch.floor(v * patch_inv).to(torch.int64) for v in (x, y))
    field_key, class_key = (k[:, None, None] for k in world.keys.unbind(1))
    words = counter_hash(counter_hash(field_key, ix), iy)
    normal = NORMAL_QUANTILES_TORCH.to(depth.device)[(words >> NORMAL_SHIFT) & 0xFFF]
    return normal, counter_hash(counter_hash(class_key, ix), iy)


def misread_threshold(distance: torch.Tensor, cos: torch.Tensor, knobs: ViewpointKnobs) -> torch.Tensor:
    """(n, h, w) float32 probit of each pixel's misread probability from its range (metres) and the
    cosine of its incidence (``view_geometry``)."""
    oblique = (1.0 - cos).mul_(knobs.slope_oblique)
    return (distance - NEAR_M).mul_(knobs.slope_range).add_(knobs.z_near).add_(oblique)


def wrong_classes(semantic: torch.Tensor, keys: torch.Tensor, blob: int, lookalike_max: int) -> torch.Tensor:
    """(n, h, w) uint8 class each pixel takes if misread: drawn per nearest grid node (one draw for every
    pixel of the node's blob), a look-alike of its own class (:data:`SIMILAR_TABLE`) where the draw's 24
    bits are below ``lookalike_max`` and it has one, else one of the 39 other classes 1..40."""
    n, h, w = semantic.shape
    dev = semantic.device
    rows, cols = (blob_weights(size, blob) for size in (h, w))
    nodes = rows.nodes * cols.nodes
    class_keys = counter_hash(keys, STREAM_CLASS)[:, None, None]
    words = counter_hash(class_keys, torch.arange(nodes, device=dev)[:, None])  # (n, nodes, 1)
    # Each node's wrong class for each true class (n, nodes, 41), then one lookup per pixel.
    per_node = wrong_class_rule(torch.arange(NUM_CLASSES, device=dev), words, lookalike_max).view(-1)
    nearest = torch.tensor(rows.nearest[:, None] * cols.nodes + cols.nearest, device=dev)  # (h, w)
    frame = torch.arange(n, device=dev)[:, None, None] * nodes
    return per_node[(nearest + frame) * NUM_CLASSES + semantic.long()]


def wrong_class_rule(label: torch.Tensor, words: torch.Tensor, lookalike_max: int) -> torch.Tensor:
    """uint8 class that a misread of class ``label`` (int64, 1..40) takes under the random ``words`` (int64;
    the two broadcast): a look-alike (:data:`SIMILAR_TABLE`) where the word's 24 look-alike bits are below
    ``lookalike_max`` and the class has one, else one of the 39 other classes 1..40."""
    table, count = SIMILAR_TABLE.to(label.device), SIMILAR_COUNT.to(label.device)[label]
    pick = words & 0xFFFF
    lookalike = table.view(-1)[label * table.shape[1] + ((pick * count) >> 16)]
    other = (label + ((pick * (NUM_CLASSES - 2)) >> 16)) % (NUM_CLASSES - 1) + 1
    look = (((words >> LOOKALIKE_SHIFT) & 0xFFFFFF) < lookalike_max) & (count > 0)
    return torch.where(look, lookalike, other).to(torch.uint8)


def bleed_labels(
    semantic: torch.Tensor, side: torch.Tensor, random: torch.Tensor | None, threshold: int
) -> torch.Tensor:
    """Each pixel whose byte is below ``threshold`` takes its neighbour's label on its frame's ``side``
    (n,) int64 (0 from the left, 1 right, 2 above, 3 below; the image edge is its own neighbour); ``random``
    (n, h, w) uint8, or None when every pixel bleeds."""
    n, h, w = semantic.shape
    dev = semantic.device
    # The four neighbour images (the image edge repeats itself): from the left, right, above, below.
    shifted = torch.empty((4, n, h, w), dtype=torch.uint8, device=dev)
    shifted[0, :, :, 1:], shifted[0, :, :, 0] = semantic[:, :, :-1], semantic[:, :, 0]
    shifted[1, :, :, :-1], shifted[1, :, :, -1] = semantic[:, :, 1:], semantic[:, :, -1]
    shifted[2, :, 1:], shifted[2, :, 0] = semantic[:, :-1], semantic[:, 0]
    shifted[3, :, :-1], shifted[3, :, -1] = semantic[:, 1:], semantic[:, -1]
    neighbour = shifted.view(4 * n, h, w).index_select(0, side * n + torch.arange(n, device=dev))
    if random is None:
        return neighbour
    take = (random < threshold).view(torch.uint8).neg_()  # 0x00 or 0xff
    # Branch-free select (torch.where is slow on random masks): semantic ^ ((semantic ^ neighbour) & take).
    return neighbour.bitwise_xor_(semantic).bitwise_and_(take).bitwise_xor_(semantic)
