"""``python -m sea_torchrl.evaluate policy=<name> split=val episodes=<k>``: a policy on fixed episodes.

It walks episodes ``0..k-1`` of the split's episode file (:mod:`sea_torchrl.episodes`: house, start pose and
episode seed of each), resetting each batch of envs to its episodes, so that an episode's result does not
depend on ``env.num_envs``, on the batch order or on the policy. Each episode runs ``env.max_steps`` low-level
steps (500: 20 goal periods of 25) through :func:`~sea_torchrl.envs.make_env`; the policy picks a goal per
period. It prints and writes (``out_dir``) a table of CovP and ASCP after the episode, mean and 95 %
confidence interval (normal approximation, ``1.96 * std / sqrt(k)``), and the mean curve every period, as
JSON (every episode's final value, by episode id: what ``compare`` pairs) and markdown, and the curves with
their intervals as a PNG; with ``completion.enabled=true`` also CovC and ASCC of the completed map M_cmplt.
``video=true`` writes, per batch, an MP4 of env 0 with one frame per goal period.

``seeds=[0,1,2] checkpoint=DIR/seed{seed}/policy.pt`` (``policy=sac``) evaluates one checkpoint per training
seed, one JSON each. ``split=test`` needs ``final=true`` and logs the run in ``out_dir/test_ledger.txt``.
docs/evaluate.md has the JSON keys.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import torch
from hydra.core.config_store import ConfigStore
from tqdm import tqdm

from sea_torchrl.cli import command
from sea_torchrl.config import RunConfig, check
from sea_torchrl.curves_plot import plot_curves
from sea_torchrl.episodes import SPLIT_SIZES, Episode, EpisodeFile, load_episode_file, reset_tensordict
from sea_torchrl.runs import fingerprint, write_json, write_text

POLICIES = ("random", "nearest_frontier", "utility_frontier", "confidence_frontier", "mapex", "pipe", "sac",
            "semexp", "impact")
#: The learned policies: each reads a ``checkpoint`` (the ``policy.pt`` its recipe wrote).
LEARNED_POLICIES = ("sac", "semexp", "impact")
#: The prediction-guided explorers (issue 20), whose gain kind is ``gain`` and settings ``prediction.*``.
PREDICTION_POLICIES = ("mapex", "pipe")
METRICS = ("covp", "ascp")
#: Reported too when ``completion.enabled``: the same metrics on the completed map M_cmplt.
COMPLETED_METRICS = ("covc", "ascc")
#: Table headers of the metrics.
NAMES = {"covp": "CovP", "ascp": "ASCP", "covc": "CovC", "ascc": "ASCC"}
#: The placeholder of ``checkpoint`` that ``seeds`` fills.
SEED_PLACEHOLDER = "{seed}"
#: The file in ``out_dir`` that lists every run on the test split.
TEST_LEDGER = "test_ledger.txt"


def metrics_of(cfg: RunConfig) -> tuple[str, ...]:
    """The metric keys a run reports: CovP and ASCP, and CovC and ASCC when completion is enabled."""
    return METRICS + COMPLETED_METRICS if cfg.completion.enabled else METRICS


@dataclass
class PredictionConfig:
    """``policy=mapex|pipe``: the prediction-guided explorers' settings (docs/explorers.md), metres."""

    min_distance: float = 2.5  # geodesic; nearer candidates only when no other is valid (as frontiers')
    cost_floor: float = 1.0  # the least path cost a gain is divided by
    # a in [0, 1]: cell worth (1 - a) + a (1 - m_conf); 1 = MapEx's gain; 0.5 chosen on val (explorers.md)
    uncertainty_weight: float = 0.5
    semantic_weight: float = 1.0  # gain=semantic: object-class cells count 1 + this
    block_size: float = 0.6  # candidate block side: one frontier viewpoint and one reachable cell each
    coarsen: int = 4  # the gain's grid is this many times coarser than the map (0.15 m cells)
    views: int = 8  # headings sampled per viewpoint
    rays_per_view: int = 8  # rays per heading step (views * rays_per_view around a viewpoint), even

    def __post_init__(self) -> None:
        check(self.min_distance >= 0 and self.cost_floor >= 0,
              f"min_distance and cost_floor must be >= 0 metres; got {self.min_distance}, {self.cost_floor}")
        check(0.0 <= self.uncertainty_weight <= 1.0,
              f"uncertainty_weight must lie in [0, 1]; got {self.uncertainty_weight}")
        check(self.semantic_weight >= 0, f"semantic_weight must be >= 0; got {self.semantic_weight}")
        check(self.block_size > 0, f"block_size must be > 0 metres; got {self.block_size}")
        check(all(isinstance(v, int) and v >= 1 for v in (self.coarsen, self.views, self.rays_per_view)),
              f"coarsen, views and rays_per_view must be ints >= 1; got {self.coarsen}, {self.views}, "
              f"{self.rays_per_view}")
        check(self.rays_per_view % 2 == 0, f"rays_per_view must be even; got {self.rays_per_view}")


@dataclass
class EvaluateConfig(RunConfig):
    """``python -m sea_torchrl.evaluate``: which policy, which episodes, where results go."""

    policy: str = "nearest_frontier"  # one of POLICIES
    split: str = "val"  # the split whose episode file is walked (overrides env.split)
    episodes: int = 20  # episodes 0..episodes-1 of the split's episode file
    episode_file: str = ""  # "" = the shipped file of split; else one `python -m sea_torchrl.episodes` wrote
    final: bool = False  # split=test needs final=true: test is for final tables, each run logged in out_dir
    out_dir: str = "outputs/evaluate"  # JSON, markdown (and videos) go here
    video: bool = False  # write one MP4 per batch (env 0, a frame per goal period)
    # policy=sac: the policy.pt a recipe=sac run wrote (its actor, deterministic); with seeds, a path holding
    # {seed} (e.g. runs/seed{seed}/policy.pt)
    checkpoint: str = ""
    seeds: list[int] = field(default_factory=list)  # training seeds: one run per seed; [] = one run
    # policy=mapex|pipe: what a cell seen is worth: coverage (MapEx: uncertainty) or semantic (object classes
    # weighted up); the run is named <policy> or <policy>_semantic
    gain: str = "coverage"
    prediction: PredictionConfig = field(default_factory=PredictionConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.policy in POLICIES, f"policy must be one of {POLICIES}; got {self.policy!r}")
        check(self.gain in ("coverage", "semantic"), f"gain must be coverage or semantic; got {self.gain!r}")
        check(self.split in SPLIT_SIZES, f"split must be one of {tuple(SPLIT_SIZES)}; got {self.split!r}")
        check(self.episodes >= 1, f"episodes must be >= 1; got {self.episodes}")
        check(
            self.policy != "confidence_frontier" or self.completion.enabled,
            "policy=confidence_frontier reads m_conf: it needs completion.enabled=true (without it, it is "
            "policy=nearest_frontier)",
        )
        check(
            (self.policy in LEARNED_POLICIES) == bool(self.checkpoint),
            f"checkpoint goes with policy={'|'.join(LEARNED_POLICIES)} (checkpoint=<out_dir>/policy.pt), and "
            "only with it; got "
            f"policy={self.policy!r}, checkpoint={self.checkpoint!r}",
        )
        check(
            bool(self.seeds) == (SEED_PLACEHOLDER in self.checkpoint),
            f"seeds=[...] goes with a checkpoint holding {SEED_PLACEHOLDER} (checkpoint=DIR/seed{{seed}}/"
            f"policy.pt policy=sac), and only with it; got seeds={list(self.seeds)}, "
            f"checkpoint={self.checkpoint!r}",
        )
        check(
            all(isinstance(s, int) and s >= 0 for s in self.seeds)
            and len(set(self.seeds)) == len(self.seeds),
            f"seeds must be distinct ints >= 0; got {list(self.seeds)}",
        )
        check(
            self.final == (self.split == "test"),
            "split=test is kept for final tables: it needs final=true (the run is logged in "
            f"out_dir/{TEST_LEDGER}), and final=true goes with split=test only; got split={self.split}, "
            f"final={str(self.final).lower()}",
        )


ConfigStore.instance().store(name="evaluate_schema", node=EvaluateConfig)


def make_policy(cfg: EvaluateConfig, resolution: float):
    """The explorer module that writes ``goal`` for ``cfg.policy`` (its random goals seeded by ``cfg.seed``
    and each episode's seed)."""
    from sea_torchrl.planning.frontier import ConfidenceFrontier, NearestFrontier, RandomGoal, UtilityFrontier

    agent = cfg.env.house.agent_radius
    if cfg.policy == "sac":
        return load_sac_policy(cfg)
    if cfg.policy in ("semexp", "impact"):  # one global policy network, two rewards
        from sea_torchrl.baselines.semexp.policy_io import load_policy

        return load_policy(cfg.checkpoint, cfg.mapping.local_size, cfg.device, recipe=cfg.policy)
    if cfg.policy in PREDICTION_POLICIES:
        return make_prediction_explorer(cfg, resolution)
    if cfg.policy == "random":
        return RandomGoal(seed=cfg.seed)
    if cfg.policy == "nearest_frontier":
        return NearestFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)
    if cfg.policy == "confidence_frontier":
        return ConfidenceFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)
    return UtilityFrontier(resolution, agent_radius=agent, seed=cfg.seed, backend=cfg.backend)


def make_prediction_explorer(cfg: EvaluateConfig, resolution: float):
    """:class:`~sea_torchrl.planning.mapex.MapExExplorer` or :class:`~sea_torchrl.planning.pipe.PipeExplorer`
    with ``cfg.gain`` and ``cfg.prediction``'s settings and the simulator's camera."""
    from sea_torchrl.planning.mapex import MapExExplorer
    from sea_torchrl.planning.pipe import PipeExplorer

    p = cfg.prediction
    kind = MapExExplorer if cfg.policy == "mapex" else PipeExplorer
    return kind(resolution, camera=cfg.env.camera, gain=cfg.gain, agent_radius=cfg.env.house.agent_radius,
                min_distance=p.min_distance, cost_floor=p.cost_floor, uncertainty_weight=p.uncertainty_weight,
                semantic_weight=p.semantic_weight, block_size=p.block_size, coarsen_factor=p.coarsen,
                views=p.views, rays_per_view=p.rays_per_view, seed=cfg.seed, backend=cfg.backend)


def method_name(cfg: EvaluateConfig) -> str:
    """The name a run's files and tables carry: the policy, with ``_semantic`` for ``gain=semantic`` of the
    prediction-guided explorers."""
    semantic = cfg.policy in PREDICTION_POLICIES and cfg.gain == "semantic"
    return f"{cfg.policy}_semantic" if semantic else cfg.policy


def load_sac_policy(cfg: EvaluateConfig):
    """The frozen SAC actor of ``cfg.checkpoint``, checked against this run's maps.

    Raises:
        ValueError: one line naming the file (see :func:`~sea_torchrl.sac.policy_io.load_policy`), or the
            policy reads ``m_cmplt`` / ``m_conf`` while ``completion.enabled`` is false.
    """
    from sea_torchrl.sac.policy_io import load_policy

    policy = load_policy(cfg.checkpoint, cfg.mapping.local_size, cfg.device)
    needs = policy.config.use_cmplt or policy.config.use_conf
    check(
        cfg.completion.enabled or not needs,
        f"{cfg.checkpoint} reads m_cmplt / m_conf: evaluate it with completion.enabled=true",
    )
    return policy


def episode_list(cfg: EvaluateConfig) -> tuple[EpisodeFile, tuple[Episode, ...]]:
    """The episode file of ``cfg.split`` (or ``cfg.episode_file``) and its first ``cfg.episodes`` episodes.

    Raises:
        ValueError: one line: the file is missing or bad (:func:`~sea_torchrl.episodes.load_episode_file`),
            holds fewer episodes, or was drawn in other houses than ``env.house``.
    """
    file = load_episode_file(cfg.split, cfg.episode_file)
    check(
        cfg.episodes <= len(file.episodes),
        f"episodes must be <= {len(file.episodes)} (the episodes of {file.name}); got {cfg.episodes}",
    )
    check(
        file.house_key == cfg.env.house.key,
        f"{file.name}'s starts were drawn in houses of another env.house (key {file.house_key}, this run's "
        f"{cfg.env.house.key}): write a file for these houses with python -m sea_torchrl.episodes "
        f"split={cfg.split} out=PATH and pass episode_file=PATH",
    )
    return file, file.episodes[: cfg.episodes]


def run_episodes(cfg: EvaluateConfig, policy=None) -> dict[str, torch.Tensor]:
    """Per-episode curves ``{metric: (episodes, periods) float32 m^2}`` after each goal period (the metrics of
    :func:`metrics_of`), and ``"start"``: (episodes, 3) the start poses, for :func:`episode_list`'s episodes
    in order; ``policy`` (None: :func:`make_policy`'s) writes ``goal``."""
    from sea_torchrl.envs import make_env
    from sea_torchrl.viz import period_frame, write_video

    _, episodes = episode_list(cfg)
    batch = min(cfg.env.num_envs, len(episodes))
    env_cfg = replace(cfg.env, split=cfg.split, num_scenes=max(e.scene for e in episodes) + 1)
    env = make_env(replace(cfg, env=env_cfg), num_envs=batch)
    policy = make_policy(cfg, env.base_env.scenes.resolution) if policy is None else policy
    if hasattr(policy, "prepare_env"):  # a policy that reads an observation of its own (semexp_maps)
        env = policy.prepare_env(env)
    periods = math.ceil(cfg.env.max_steps / cfg.planner.goal_period)
    metrics = metrics_of(cfg)
    curves = {m: [] for m in (*metrics, "start")}
    progress = tqdm(
        total=math.ceil(len(episodes) / batch) * periods, desc=f"evaluate {cfg.policy}", unit="period"
    )
    for first in range(0, len(episodes), batch):
        part = episodes[first : first + batch]
        keep = len(part)
        # A short last batch runs its last episode again in the spare envs; their rows are dropped.
        td = env.reset(reset_tensordict(part + part[-1:] * (batch - keep), env.device), set_state=True)
        curves["start"].append(td["pose"][:keep].clone())
        frames, rows = [], {m: [] for m in metrics}
        for _ in range(periods):
            td = env.step(policy(td))["next"]
            for m in metrics:
                rows[m].append(td[m][:, 0].clone())
            if cfg.video:
                frames.append(period_frame(env, td))
            progress.update()
        for m in metrics:
            curves[m].append(torch.stack(rows[m], 1)[:keep])
        if cfg.video:
            write_video(Path(cfg.out_dir) / f"{cfg.policy}_{part[0].id}.mp4", frames, fps=2)
    progress.close()
    return {m: torch.cat(c) for m, c in curves.items()}


def summarise(curves: dict[str, torch.Tensor]) -> dict:
    """Mean, 95 % interval half-width and the mean curve of each metric."""
    out = {}
    for m, c in curves.items():
        final = c[:, -1].double()
        half = 1.96 * float(final.std()) / math.sqrt(len(final)) if len(final) > 1 else float("nan")
        out[m] = {
            "mean": float(final.mean()),
            "ci95": half,
            "curve": c.double().mean(0).tolist(),
            "episodes": final.tolist(),
        }
    return out


def command_line(cfg: EvaluateConfig) -> str:
    """The ``evaluate`` command of ``cfg``'s main keys (the config fingerprint covers the rest)."""
    keys = f"policy={cfg.policy} split={cfg.split} episodes={cfg.episodes} seed={cfg.seed}"
    if cfg.checkpoint:
        keys += f" checkpoint={cfg.checkpoint}"
    if cfg.seeds:
        keys += f" seeds=[{','.join(str(s) for s in cfg.seeds)}]"
    if cfg.episode_file:
        keys += f" episode_file={cfg.episode_file}"
    if cfg.final:
        keys += " final=true"
    if cfg.policy in PREDICTION_POLICIES:
        keys += f" gain={cfg.gain}"
    if cfg.completion.enabled:
        keys += f" completion.enabled=true completion.checkpoint={cfg.completion.checkpoint!r}"
    return f"python -m sea_torchrl.evaluate {keys}"


def markdown(cfg: EvaluateConfig, summary: dict, method: str) -> str:
    metrics = [m for m in (*METRICS, *COMPLETED_METRICS) if m in summary]
    steps = [cfg.planner.goal_period * (i + 1) for i in range(len(summary["covp"]["curve"]))]
    cells = [f"{summary[m]['mean']:.2f} ± {summary[m]['ci95']:.2f}" for m in metrics]
    ratio = summary["ascp"]["mean"] / max(summary["covp"]["mean"], 1e-9)
    lines = [
        f"`{command_line(cfg)}`",
        "",
        "| policy | " + " | ".join(f"{NAMES[m]} m^2" for m in metrics) + " | ASCP / CovP |",
        "|---|" + "---:|" * (len(metrics) + 1),
        f"| {method} | " + " | ".join(cells) + f" | {ratio:.3f} |",
        "",
        "| low-level step | " + " | ".join(str(s) for s in steps) + " |",
        "|---|" + "---:|" * len(steps),
    ]
    for m in metrics:
        lines.append(f"| {m} m^2 | " + " | ".join(f"{v:.1f}" for v in summary[m]["curve"]) + " |")
    return "\n".join(lines)


def result_path(out_dir: str | Path, method: str, split: str, training_seed: int | None = None) -> Path:
    """The JSON of one run: ``<method>_<split>.json``, or ``<method>_<split>_seed<s>.json`` per seed."""
    suffix = "" if training_seed is None else f"_seed{training_seed}"
    return Path(out_dir) / f"{method}_{split}{suffix}.json"


def per_seed(cfg: EvaluateConfig) -> list[tuple[EvaluateConfig, int | None]]:
    """One config per training seed of ``cfg.seeds`` (its checkpoint's ``{seed}`` filled), with the seed;
    without seeds, ``cfg`` and None."""
    if not cfg.seeds:
        return [(cfg, None)]
    return [(replace(cfg, checkpoint=cfg.checkpoint.replace(SEED_PLACEHOLDER, str(s)), seeds=[]), s)
            for s in cfg.seeds]


def evaluate_one(cfg: EvaluateConfig, training_seed: int | None, file: EpisodeFile,
                 episodes: tuple[Episode, ...]) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """Run one policy (one checkpoint) on ``episodes``; the JSON it writes (the keys of docs/evaluate.md) and
    its curves.

    Raises:
        ValueError: ``training_seed`` is not the seed the checkpoint records.
    """
    policy = make_policy(cfg, cfg.env.house.resolution)
    method, seed = method_name(cfg), training_seed
    if cfg.policy in LEARNED_POLICIES:
        method = policy.recipe
        check(
            training_seed is None or policy.training_seed in (None, training_seed),
            f"{cfg.checkpoint} was trained with seed {policy.training_seed}, not {training_seed}",
        )
        seed = policy.training_seed if training_seed is None else training_seed
    curves = run_episodes(cfg, policy)
    summary = summarise({m: curves[m] for m in metrics_of(cfg)})
    result = {
        "method": method,
        "training_seed": seed,
        "episode_file": cfg.episode_file or file.name,
        "episode_ids": [e.id for e in episodes],
        "episode_scenes": [e.scene for e in episodes],
        "config": asdict(cfg),
        **summary,
    }
    return result, curves


def log_test_run(cfg: EvaluateConfig) -> Path:
    """Append a line to ``out_dir/test_ledger.txt``: UTC time, command, git commit, config fingerprint."""
    try:
        described = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=40"],
                                   cwd=Path(__file__).parent, capture_output=True, text=True, timeout=30)
        commit = described.stdout.strip() if described.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"  # no git, or not a checkout (an installed package)
    config = hashlib.sha256(fingerprint(asdict(cfg)).encode()).hexdigest()[:16]
    time = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    path = Path(cfg.out_dir) / TEST_LEDGER
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as ledger:  # appended, never rewritten: every look at test stays on record
        ledger.write(f"{time}\t{command_line(cfg)}\tcommit {commit}\tconfig {config}\n")
    return path


def run(cfg: EvaluateConfig) -> str:
    """Evaluate (once per training seed of ``cfg.seeds``), write each run's JSON, markdown and PNG into
    ``cfg.out_dir``; return the markdown tables."""
    file, episodes = episode_list(cfg)
    if cfg.split == "test":
        log_test_run(cfg)  # before the run: an interrupted look at test is a look too
    tables = []
    for one, training_seed in per_seed(cfg):
        result, curves = evaluate_one(one, training_seed, file, episodes)
        path = write_json(result_path(cfg.out_dir, result["method"], cfg.split, training_seed), result)
        table = markdown(one, {m: result[m] for m in metrics_of(one)}, result["method"])
        write_text(path.with_suffix(".md"), table + "\n")
        title = f"{result['method']} on {cfg.split}"
        plot_curves(path.with_name(f"{path.stem}_curves.png"), {m: curves[m] for m in metrics_of(one)},
                    cfg.planner.goal_period, title)
        tables.append(table)
    hint = compare_command(Path(cfg.out_dir), cfg.split)
    return "\n\n".join(tables + ([hint] if hint else []))


def compare_command(out_dir: Path, split: str) -> str | None:
    """The ``compare`` command over every ``*_<split>*.json`` in ``out_dir`` once there are two or more
    methods (baseline: ``random`` if present, else the first by name); None before that.

    Examples:
        >>> import tempfile
        >>> d = Path(tempfile.mkdtemp())
        >>> for name in ("random_val.json", "sac_val_seed0.json", "sac_val_seed1.json"):
        ...     _ = (d / name).write_text("{}")
        >>> print(compare_command(d, "val").replace(str(d) + "/", "").split(": ")[1])
        python -m sea_torchrl.compare baseline=random_val.json runs=[sac_val_seed0.json,sac_val_seed1.json]
    """
    files = sorted(out_dir.glob(f"*_{split}.json")) + sorted(out_dir.glob(f"*_{split}_seed*.json"))
    if len({f.name.split(f"_{split}")[0] for f in files}) < 2:
        return None
    base = next((f for f in files if f.name == f"random_{split}.json"), files[0])
    runs = ",".join(str(f) for f in files if f != base)
    return f"compare these runs: python -m sea_torchrl.compare baseline={base} runs=[{runs}]"


@command("evaluate")
def main(cfg: EvaluateConfig) -> None:
    print(run(cfg))


if __name__ == "__main__":
    main()
