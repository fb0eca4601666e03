"""Viewpoint-dependent perception: the env's episode seeds that key the noise, and the viewpoint noise model
(misread rate against range and obliquity, blobs, look-alikes, batch independence, the kernel twin)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv

from sea_torchrl.camera import Camera, pixel_ray_slopes, view_geometry
from sea_torchrl.categories import CLASS_INDEX, FLOOR, WALL
from sea_torchrl.config import EnvConfig, MappingConfig, RunConfig
from sea_torchrl.envs import make_mapping
from sea_torchrl.sim._noise_tables import NEAR_M
from sea_torchrl.sim.actions import MOVE_FORWARD, TURN_LEFT
from sea_torchrl.sim.env import IndoorExplorationEnv
from sea_torchrl.sim.segmentation import SegmentationNoise, corrupt_observation
from sea_torchrl.transforms import ExplorationMetrics
from sea_torchrl.twins import TWINS
from tests.conftest import ascii_scene
from tests.twin_cases import CASES


def test_episode_seeds_are_drawn_per_reset_or_taken_from_the_reset_entry(two_rooms):
    env = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=4)
    env.reset()
    first = env.episode_seed.clone()
    assert first.dtype == torch.int64 and first.shape == (3,) and len(set(first.tolist())) == 3
    again = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=4)
    again.reset()
    assert torch.equal(again.episode_seed, first)  # one env seed, one sequence of episode seeds
    # A partial reset draws new seeds for the reset envs only.
    env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, [3]))
    assert env.episode_seed[[0, 2]].tolist() == first[[0, 2]].tolist() and env.episode_seed[1] != first[1]
    # The reset entry sets them (for the reset envs only); an all-False mask changes nothing.
    given = torch.tensor([7, -2**63, 2**63 - 1])
    env.reset(TensorDict({"_reset": torch.tensor([True, True, False]), "episode_seed": given}, [3]),
              set_state=True)
    assert env.episode_seed[:2].tolist() == given[:2].tolist() and env.episode_seed[2] == first[2]
    state = env._episode_rng.get_state()
    env.reset(TensorDict({"_reset": torch.zeros(3, dtype=torch.bool), "episode_seed": given + 1}, [3]),
              set_state=True)
    assert env.episode_seed[:2].tolist() == given[:2].tolist()
    assert torch.equal(env._episode_rng.get_state(), state)


def test_episode_seeds_leave_the_scene_and_start_draws_as_they_were(two_rooms, walled_room):
    # The seeds come from a generator of their own: given or drawn, the scenes and starts are the same.
    scenes, exact = [two_rooms, walled_room], SegmentationNoise.exact()
    drawn = IndoorExplorationEnv(scenes, num_envs=4, noise=exact, seed=2)
    drawn.reset()
    given = IndoorExplorationEnv(scenes, num_envs=4, noise=exact, seed=2)
    given.reset(TensorDict({"episode_seed": torch.arange(4)}, [4]), set_state=True)
    assert torch.equal(given._rng.get_state(), drawn._rng.get_state())
    assert torch.equal(given.pose, drawn.pose) and torch.equal(given.scene_idx, drawn.scene_idx)
    assert given.episode_seed.tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("bad", [torch.arange(3, dtype=torch.int32), torch.arange(2), [1, 2, 3]])
def test_a_bad_episode_seed_entry_is_refused(two_rooms, bad):
    env = IndoorExplorationEnv([two_rooms], num_envs=3, noise=SegmentationNoise.exact(), seed=0)
    with pytest.raises(ValueError, match="'episode_seed' must be a \\(3,\\) int64 tensor"):
        env._set_episode_seeds({"episode_seed": bad}, torch.arange(3))


# --- the viewpoint noise model on hand-made frames of known geometry
CAM = Camera(image_width=64, image_height=64)
MISREAD_ONLY = {"boundary_prob": 0.0, "missing_prob": 0.0, "depth_noise_far": 0.0}
#: The issue's example (misread 0.15 head-on at 1 m, 0.65 at 5 m or grazing), misreads alone, the field
#: drawn anew in every frame (no persistent part: the frames below have no pose).
EXAMPLE = SegmentationNoise(misread_near=0.15, misread_far=0.65, misread_grazing=0.65, persistence=0.0,
                            **MISREAD_ONLY)


def noisy(depth: torch.Tensor, semantic: torch.Tensor, noise: SegmentationNoise, seed: int = 0,
          backend: str = "auto") -> tuple[torch.Tensor, torch.Tensor]:
    """The noisy frames of ``depth`` (n, h, w) and ``semantic`` (n, h, w), frame i keyed (seed, step i)."""
    n = depth.shape[0]
    return corrupt_observation(depth[:, None], semantic, noise, backend=backend, camera=CAM,
                               episode_seed=torch.full((n,), seed), step=torch.arange(n))


def wall(distance: float, tilt_deg: float = 0.0, frames: int = 1) -> torch.Tensor:
    """(frames, h, w) forward depth of a vertical wall at ``distance`` metres along the optical axis, turned
    ``tilt_deg`` about the vertical (0: frontal); 0 (no reading) where it faces away or lies past 5 m."""
    a, _ = pixel_ray_slopes(CAM)
    t = math.radians(tilt_deg)
    facing = math.cos(t) + a * math.sin(t)
    z = torch.where(facing > 0, distance * math.cos(t) / facing.clamp(min=1e-6), 0.0)
    z = torch.where(z < 5.0, z, 0.0)
    return z.expand(frames, CAM.image_height, -1).contiguous()


def expected_rate(depth: torch.Tensor, noise: SegmentationNoise, where: torch.Tensor) -> float:
    """The model's mean misread probability over the pixels ``where`` of the frames ``depth``:
    Phi(z_near + slope * (range - 1 m) + (1 - cos) * (z_grazing - z_near)) from view_geometry."""
    k = noise.viewpoint_knobs()
    rng, cos = view_geometry(depth[:, None], CAM)
    probit = k.z_near + k.slope_range * (rng - NEAR_M) + k.slope_oblique * (1 - cos)
    return float((0.5 * (1 + torch.erf(probit / math.sqrt(2))))[where].mean())


def test_the_misread_rate_is_the_models_probability_and_rises_with_range_and_obliquity():
    # Over 600 frames (about 16 blobs each) the measured rate has an sd near 0.004.
    noise, frames = EXAMPLE, 600
    labels = torch.full((frames, 64, 64), WALL, dtype=torch.uint8)
    axis = torch.zeros(64, 64, dtype=torch.bool)
    axis[24:40, 24:40] = True  # near the optical axis: range about the distance, about head-on
    rates = {}
    for name, depth in (("1 m", wall(1.0, frames=frames)), ("4.5 m", wall(4.5, frames=frames)),
                        ("1.5 m head-on", wall(1.5, frames=frames)),
                        ("1.5 m at 70 deg", wall(1.5, 70.0, frames))):
        _, s = noisy(depth, labels, noise)
        seen = depth > 0
        measured = float((s != labels)[seen].float().mean())
        assert abs(measured - expected_rate(depth, noise, seen)) < 0.02, name
        rates[name] = measured
        rates[name, "axis"] = float((s != labels)[:, axis].float().mean())
    assert 0.1 < rates["1 m", "axis"] < 0.2 and 0.45 < rates["4.5 m", "axis"] < 0.65
    assert rates["4.5 m"] > rates["1 m"] + 0.4
    assert rates["1.5 m at 70 deg", "axis"] > rates["1.5 m head-on", "axis"] + 0.25


def test_misreads_come_in_blobs():
    # On a frontal wall the errors of neighbouring pixels correlate strongly, those 40 pixels apart hardly.
    labels = torch.full((200, 64, 64), WALL, dtype=torch.uint8)
    _, s = noisy(wall(2.5, frames=200), labels, EXAMPLE)
    wrong = (s != labels).float()

    def correlation(dx: int) -> float:
        a, b = wrong[:, :, : 64 - dx].flatten(), wrong[:, :, dx:].flatten()
        return float(torch.corrcoef(torch.stack([a, b]))[0, 1])

    assert correlation(1) > 0.8 and abs(correlation(40)) < 0.05
    assert 0.2 < float(wrong.mean()) < 0.8


def test_misreads_prefer_look_alikes_and_keep_void_void():
    chair, floor = CLASS_INDEX["chair"], FLOOR
    labels = torch.full((100, 64, 64), chair, dtype=torch.uint8)
    labels[:, :, 32:] = floor
    labels[:, 50:] = 0
    noise = SegmentationNoise(misread_near=0.5, misread_far=0.6, misread_grazing=0.6, lookalike_prob=0.8,
                              persistence=0.0,
                              **MISREAD_ONLY)
    _, s = noisy(wall(1.5, frames=100), labels, noise)
    assert (s[:, 50:] == 0).all()
    misread_chairs = s[(labels == chair) & (s != chair)]
    lookalike = torch.isin(misread_chairs, torch.tensor([CLASS_INDEX["stool"], CLASS_INDEX["seating"]]))
    assert misread_chairs.numel() > 10_000
    assert abs(float(lookalike.float().mean()) - (0.8 + 0.2 * 2 / 39)) < 0.05  # chance: 2 of 39
    # Floor has no look-alike: its misreads spread over the 39 other classes.
    misread_floor = s[(labels == floor) & (s != floor)]
    counts = torch.bincount(misread_floor.long(), minlength=41)
    assert counts[0] == 0 and counts[floor] == 0 and int((counts > 0).sum()) == 39


def test_each_frame_has_the_noise_of_its_key_whatever_the_batch():
    depth = torch.stack([wall(1.2), wall(2.0, 30.0), wall(3.5, -20.0)])[:, 0]
    labels = torch.randint(1, 41, (3, 8, 8), generator=torch.Generator().manual_seed(0), dtype=torch.uint8)
    labels = labels.repeat_interleave(8, 1).repeat_interleave(8, 2).contiguous()
    seeds, steps = torch.tensor([11, -5, 2**62]), torch.tensor([0, 7, 499])
    poses = torch.tensor([[0.0, 0.0, 0.0], [-3.0, 2.5, 2.0], [40.0, -7.0, -1.0]])
    for backend in ("torch", "kernel"):
        d3, s3 = corrupt_observation(depth[:, None], labels, SegmentationNoise(), backend=backend, camera=CAM,
                                     episode_seed=seeds, step=steps, pose=poses)
        for i in (2, 0, 1):
            d1, s1 = corrupt_observation(depth[i : i + 1, None], labels[i : i + 1], SegmentationNoise(),
                                         backend=backend, camera=CAM, episode_seed=seeds[i : i + 1],
                                         step=steps[i : i + 1], pose=poses[i : i + 1])
            assert torch.equal(s1[0], s3[i]) and torch.equal(d1[0], d3[i]), (backend, i)
    # Another step or another episode seed: other noise.
    _, other = corrupt_observation(depth[:, None], labels, SegmentationNoise(), camera=CAM,
                                   episode_seed=seeds, step=steps + 1, pose=poses)
    assert not torch.equal(other, s3)


def test_env_observations_depend_on_the_episode_seed_and_not_on_the_batch(two_rooms):
    # Env 1 of a batch of 3 and a lone env at its pose with its episode seed see the same noisy frames.
    starts = torch.tensor([[0.6, 0.6, 0.0], [1.8, 0.8, 1.0], [2.0, 0.4, 3.0]])
    batch = IndoorExplorationEnv([two_rooms], num_envs=3, start_pose=starts, seed=1)
    alone = IndoorExplorationEnv([two_rooms], num_envs=1, start_pose=starts[1], seed=9)
    batch.reset(), alone.reset()
    alone.episode_seed[0] = batch.episode_seed[1]  # the frames from step 1 on are keyed by it
    actions = torch.tensor([[0, 1, 0], [1, 0, 2], [0, 0, 0]])
    td3, td1 = TensorDict({}, [3]), TensorDict({}, [1])
    for a in actions:
        td3 = batch.step(td3.set("action", a))["next"]
        td1 = alone.step(td1.set("action", a[1:2]))["next"]
        assert torch.equal(td3["semantic"][1], td1["semantic"][0])
        assert torch.equal(td3["depth"][1], td1["depth"][0])
    assert not torch.equal(td3["semantic"][0], td3["semantic"][1])


def test_the_kernel_gives_the_torch_ops_numbers_on_every_switch():
    # The walk of tests/test_twins.py checks three seeds of the case; twelve cover every combination of
    # misreads, blob sizes, bleed thresholds, missing pixels and depth noise at least once.
    twin = next(t for t in TWINS if t.name == "sim.viewpoint_noise")
    for seed in range(12):
        args, _, _ = CASES[twin.name](seed)
        torch_out, kernel_out = twin.torch_impl(*args), twin.kernel_impl(*args)
        assert torch.equal(torch_out[0], kernel_out[0]) and torch.equal(torch_out[1], kernel_out[1]), seed


def test_depth_noise_grows_with_range_and_keeps_no_reading():
    noise = SegmentationNoise(misread_near=0.0, misread_far=0.0, misread_grazing=0.0, boundary_prob=0.0,
                              missing_prob=0.0, depth_noise_far=0.02)
    labels = torch.full((20, 64, 64), WALL, dtype=torch.uint8)
    for distance in (1.0, 4.0):
        depth = wall(distance, frames=20)
        depth[:, :4] = 0.0
        d, s = noisy(depth, labels, noise)
        assert torch.equal(s, labels) and (d[:, 0, :4] == 0).all()
        rng, _ = view_geometry(depth[:, None], CAM)
        relative = (d[:, 0] / depth - 1)[depth > 0] / rng[depth > 0]  # sd 0.02 / 5 m per metre of range
        assert abs(float(relative.std()) - 0.02 / 5.0) < 0.1 * 0.02 / 5.0
    far = corrupt_observation(wall(4.9, frames=20)[:, None], labels, noise, max_depth=4.9, camera=CAM,
                              episode_seed=torch.zeros(20, dtype=torch.long), step=torch.arange(20))[0]
    assert (far <= 4.9).all() and (far == 0).any()


def test_bleed_and_missing_pixels():
    labels = torch.full((40, 64, 64), WALL, dtype=torch.uint8)
    labels[:, :, 32:] = FLOOR
    _, s = noisy(wall(2.0, frames=40), labels, SegmentationNoise(misread_near=0.0, misread_far=0.0,
                 misread_grazing=0.0, boundary_prob=1.0, missing_prob=0.05, depth_noise_far=0.0))
    missing = s == 0
    assert abs(float(missing.float().mean()) - 0.05) < 0.01
    moved = (s != labels) & ~missing
    assert moved.any() and (moved[:, :, :31] == 0).all() and (moved[:, :, 33:] == 0).all()  # only the edge


def test_exact_knobs_return_the_inputs():
    depth, labels = wall(2.0, frames=2), torch.full((2, 64, 64), WALL, dtype=torch.uint8)
    for noise in (SegmentationNoise.exact(), SegmentationNoise(misread_near=0.0, misread_far=0.0,
                  misread_grazing=0.0, boundary_prob=0.0, missing_prob=0.0, depth_noise_far=0.0)):
        d, s = corrupt_observation(depth[:, None], labels, noise)  # no camera or keys needed
        assert torch.equal(d, depth[:, None]) and s is labels


@pytest.mark.parametrize(("knobs", "message"), [
    ({"model": "tiles"}, "model must be one of"),
    ({"misread_near": 0.0}, "all be 0 \\(no misreads\\) or all in \\(0, 1\\)"),
    ({"misread_far": 1.0}, "all be 0 \\(no misreads\\) or all in \\(0, 1\\)"),
    ({"misread_far": 0.1}, "misread_far and misread_grazing must be >= misread_near"),
    ({"blob_size": 0}, "blob_size must be an int >= 1 pixels; got 0"),
    ({"lookalike_prob": 1.5}, "lookalike_prob must be a number in \\[0, 1\\]; got 1.5"),
    ({"depth_noise_far": -0.1}, "depth_noise_far must be a finite number >= 0"),
])
def test_bad_viewpoint_knobs_are_refused(knobs, message):
    with pytest.raises(ValueError, match=message):
        SegmentationNoise(**knobs)


def test_the_viewpoint_model_needs_its_camera_and_keys():
    depth, labels = wall(2.0, frames=2)[:, None], torch.full((2, 64, 64), WALL, dtype=torch.uint8)
    keys = {"episode_seed": torch.zeros(2, dtype=torch.long), "step": torch.zeros(2, dtype=torch.long)}
    with pytest.raises(ValueError, match="needs camera="):
        corrupt_observation(depth, labels, SegmentationNoise(), **keys)
    with pytest.raises(ValueError, match="needs camera="):
        corrupt_observation(depth, labels, SegmentationNoise(), camera=Camera(), **keys)
    with pytest.raises(ValueError, match="needs step=, a \\(2,\\) int64 tensor"):
        corrupt_observation(depth, labels, SegmentationNoise(), camera=CAM, episode_seed=keys["step"])
    with pytest.raises(TypeError, match="generator"):
        corrupt_observation(depth, labels, SegmentationNoise(model="uniform"), camera=CAM, **keys)


# --- the persistent (world-anchored) part of the field
PERSISTENT = SegmentationNoise(misread_near=0.15, misread_far=0.65, misread_grazing=0.65, persistence=1.0,
                               **MISREAD_ONLY)


def noisy_at(depth: torch.Tensor, labels: torch.Tensor, noise: SegmentationNoise, pose: torch.Tensor,
             seeds: torch.Tensor, backend: str = "auto") -> torch.Tensor:
    """The noisy labels of frames ``depth`` (n, h, w) taken at ``pose`` (n, 3) in episodes ``seeds`` (n,),
    frame i at step i."""
    n = depth.shape[0]
    return corrupt_observation(depth[:, None], labels, noise, backend=backend, camera=CAM, episode_seed=seeds,
                               step=torch.arange(n), pose=pose)[1]


@pytest.mark.parametrize("backend", ["torch", "kernel"])
def test_a_persistent_field_misreads_a_patch_alike_in_every_view_from_the_same_place(backend):
    frames = 6
    labels = torch.full((frames, 64, 64), WALL, dtype=torch.uint8)
    depth, pose = wall(2.5, frames=frames), torch.tensor([[0.3, -0.2, 0.1]]).expand(frames, 3)
    seeds = torch.full((frames,), 7)
    alike = noisy_at(depth, labels, PERSISTENT, pose, seeds, backend)
    assert (alike != labels).any() and (alike == alike[:1]).all()  # same misreads, same wrong classes
    independent = SegmentationNoise(**{**vars(PERSISTENT), "persistence": 0.0})
    fresh = noisy_at(depth, labels, independent, pose, seeds, backend)
    assert not (fresh == fresh[:1]).all()
    other_episode = noisy_at(depth, labels, PERSISTENT, pose, seeds + 1, backend)
    assert not torch.equal(other_episode, alike)


def test_a_persistent_field_keeps_the_models_misread_rate():
    # 400 episodes of a frontal wall at 2 m: each frame holds about 16 patches of 0.25 m, so the rate over
    # the episodes has an sd near 0.01.
    episodes = 400
    labels = torch.full((episodes, 64, 64), WALL, dtype=torch.uint8)
    depth = wall(2.0, frames=episodes)
    pose = torch.zeros(episodes, 3)
    s = noisy_at(depth, labels, PERSISTENT, pose, torch.arange(episodes))
    seen = depth > 0
    assert abs(float((s != labels)[seen].float().mean()) - expected_rate(depth, PERSISTENT, seen)) < 0.03


def test_under_a_persistent_field_a_closer_view_reads_right_only_more():
    # One wall at x = 4.6 m seen head-on from x = 0 (4.6 m) and from x = 3.6 m (1 m), the same heading, in
    # 40 episodes. A pixel is misread where the patch's normal lies below its view's threshold, and the near
    # view's thresholds are all below the far view's: a patch misread from near is misread from far, and
    # some patches misread from far are read right from near.
    episodes = 40
    depth = torch.stack([wall(4.6), wall(1.0)])[:, 0].repeat(episodes, 1, 1)
    labels = torch.full(depth.shape, WALL, dtype=torch.uint8)
    pose = torch.tensor([[0.0, 0.0, 0.0], [3.6, 0.0, 0.0]]).repeat(episodes, 1)
    seeds = torch.arange(episodes).repeat_interleave(2)
    wrong = noisy_at(depth, labels, PERSISTENT, pose, seeds) != labels
    left, up = pixel_ray_slopes(CAM)
    patch = torch.floor(depth * left / PERSISTENT.patch_size).long()  # y patch of each pixel (x is one patch)
    fixed = 0
    for e in range(episodes):
        far, near = (wrong[2 * e + k][depth[2 * e + k] > 0] for k in (0, 1))
        far_patch, near_patch = (patch[2 * e + k][depth[2 * e + k] > 0] for k in (0, 1))
        for p in near_patch.unique():
            if not (far_patch == p).any():
                continue
            near_wrong, far_wrong = near[near_patch == p], far[far_patch == p]
            assert not near_wrong.any() or far_wrong.all(), (e, int(p))
            fixed += int(far_wrong.all() and not near_wrong.any())
    assert fixed >= 10


def test_persistence_needs_the_frames_poses():
    labels = torch.full((1, 64, 64), WALL, dtype=torch.uint8)
    with pytest.raises(ValueError, match=r"persistence > 0 needs pose=, a \(1, 3\) float tensor"):
        corrupt_observation(wall(2.0)[:, None], labels, PERSISTENT, camera=CAM,
                            episode_seed=torch.tensor([0]), step=torch.tensor([0]))
    with pytest.raises(ValueError, match="patch_size must be a finite number > 0 metres; got 0"):
        SegmentationNoise(patch_size=0)


def test_a_policy_that_looks_again_from_closer_maps_more_accurately():
    # A 6 m hall with furniture at its east end, seen from its west end: one policy turns on the spot for
    # 36 steps; the other turns once round, walks 3.5 m east and turns once round there. Under the default
    # world (viewpoint noise, evidence fusion) the second maps its cells more often right: ASCP / CovP
    # higher in each of four episodes (one start; the episodes differ in their noise).
    rows = (["#" + "." * 54 + "TTTCCCB#"] * 6 + ["#" + "." * 61 + "#"] * 10
            + ["#" + "." * 54 + "BBBTTTC#"] * 6)
    scene = ascii_scene("\n".join(["#" * 63, *rows, "#" * 63]))
    cfg = RunConfig(env=EnvConfig(num_envs=4), mapping=MappingConfig(map_size=256))
    runs = {}
    for name, actions in (("stays", [TURN_LEFT] * 36),
                          ("closer", [TURN_LEFT] * 12 + [MOVE_FORWARD] * 14 + [TURN_LEFT] * 12)):
        sim = IndoorExplorationEnv([scene], num_envs=4, start_pose=torch.tensor([0.6, 1.2, 0.0]), seed=5)
        env = TransformedEnv(sim, Compose(make_mapping(cfg, sim.scenes.resolution),
                                          ExplorationMetrics(scenes=sim.scenes)))
        td = env.reset()
        for a in actions:
            td = env.step(td.set("action", torch.full((4,), a)))["next"]
        runs[name] = td["ascp"][:, 0] / td["covp"][:, 0]
    assert (runs["closer"] > runs["stays"] + 0.1).all(), runs
