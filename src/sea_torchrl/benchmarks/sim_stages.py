"""Where a simulator step goes: each stage's torch ops against its CPU kernel, on the same state.

For each N the env (generated houses, the config's camera and noise) takes a few random steps; then each
stage of a step is called again on that state with ``backend="torch"`` and ``"kernel"`` in alternate
rounds (:func:`~sea_torchrl.benchmarks.backends.median_ms`): the agents' motion
(:func:`~sea_torchrl.sim.motion.step_agents`), the render (:class:`~sea_torchrl.sim.render.RayCaster`),
the bleed's random bytes (:func:`~sea_torchrl.sim.segmentation.random_words`; the kernel column is torch's
own generator unless ``env.mt_kernel=true``), the whole label and depth noise
(:func:`~sea_torchrl.sim.segmentation.corrupt_observation`) and the env's whole ``_step``. Each backend
computes the same numbers (tested), so only the time differs.

Examples:
    >>> from sea_torchrl.config import EnvConfig, RunConfig
    >>> table = run(RunConfig(env=EnvConfig(num_scenes=1)), sizes=(2,), warm_steps=1, repeats=1)
    >>> table.splitlines()[0], len(table.splitlines())
    ('| N | stage | torch ms | kernel ms | torch / kernel |', 7)
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from sea_torchrl.benchmarks.backends import median_ms, table
from sea_torchrl.config import RunConfig
from sea_torchrl.envs import make_sim_env
from sea_torchrl.sim.motion import step_agents
from sea_torchrl.sim.segmentation import corrupt_observation, random_words


def time_stages(
    cfg: RunConfig, n: int, warm_steps: int = 5, repeats: int = 20
) -> dict[str, dict[str, float]]:
    """Median milliseconds per call of each stage of a simulator step at batch size ``n``, per backend.

    Returns:
        ``{stage: {"torch": ms, "kernel": ms}}``.
    """
    env = make_sim_env(cfg, num_envs=n)
    td, gen = env.reset(), torch.Generator().manual_seed(cfg.seed)
    for _ in range(warm_steps):
        td = env.step(td.set("action", torch.randint(3, (n,), generator=gen)))["next"]
    scenes, caster, noise = env.scenes, env._caster, env.noise
    action = torch.randint(3, (n,), generator=gen)
    depth, semantic = td["depth"], td["semantic"]
    words = -(-semantic.numel() // 8)
    noise_rng = torch.Generator().manual_seed(cfg.seed)

    def render(backend: str) -> None:
        caster.backend = backend
        caster(scenes, env.scene_idx, env.pose)

    def step(backend: str) -> None:
        env.backend = caster.backend = backend
        env._step(td.set("action", action))

    stages: dict[str, Callable[[str], object]] = {
        "motion": lambda b: step_agents(env.pose, action, scenes.navigable, env.scene_idx, scenes.resolution,
                                        forward_step=env.forward_step, turn_angle=env.turn_angle, backend=b),
        "render": render,
        "bleed bytes": lambda b: random_words(words, noise_rng, b, env.mt_kernel),
        "label + depth noise": lambda b: corrupt_observation(depth, semantic, noise, noise_rng,
                                                             max_depth=env.camera.max_depth, backend=b,
                                                             mt_kernel=env.mt_kernel, camera=env.camera,
                                                             episode_seed=env.episode_seed,
                                                             step=env.step_count, pose=env.pose),
        "env _step": step,
    }
    times = median_ms(stages, repeats)
    env.backend = caster.backend = cfg.backend
    return times


def run(cfg: RunConfig, sizes: tuple[int, ...] = (64,), warm_steps: int = 5, repeats: int = 20) -> str:
    """Markdown table: milliseconds per call of each simulator stage with the torch ops and the CPU kernels.

    Args:
        cfg: the run config (scenes, camera, noise; the kernels run on a CPU only).
        sizes: batch sizes N.
        warm_steps: random steps before timing.
        repeats: timed rounds per stage; the median is reported.
    """
    rows = [(n, name, ms) for n in sizes for name, ms in time_stages(cfg, n, warm_steps, repeats).items()]
    return table(rows)
