"""`SEAReward`: SEA's reward for each long-term goal period (paper III.C), one term per key."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded

from sea_torchrl.geometry import goal_disk
from sea_torchrl.transforms.base import EnvTransform, selected

#: How the confidence term reads ``m_conf`` at the goal (the class card: ``conf_mode``).
CONF_MODES: tuple[str, ...] = ("uncertainty", "confidence", "gain", "off")
#: The per-term keys, in the order of the reward's sum.
TERMS: tuple[str, ...] = ("r_cover", "r_asc", "r_conf")


@dataclass
class RewardState:
    """What one env's :class:`SEAReward` remembers from the start of the current goal period.

    Attributes:
        previous: (N, 2) float64 m^2, CovP and the accurate-coverage metric (ASCC) at the period's start.
        corner: (N, 2) int64, the full-map cell of the local map's corner at the period's start.
        m_conf: (N, M, M) float32 in [0, 1], the local confidence map at the period's start (None without
            the confidence term).
    """

    previous: torch.Tensor
    corner: torch.Tensor
    m_conf: torch.Tensor | None


def shifted_disk_mean(
    after: torch.Tensor, before: torch.Tensor, disk: torch.Tensor, shift: torch.Tensor
) -> torch.Tensor:
    """Mean over each disk of the ``after`` map, read at the same full-map cells after the local window moved.

    Args:
        after: (N, M, M) float, the local map at the period's end.
        before: (N, M, M) float, the local map at the period's start; it stands in for cells that left the
            window (their value is not known after the period).
        disk: (N, M, M) bool, cells of the start window.
        shift: (N, 2) int64, start corner minus end corner: a start cell ``c`` is end cell ``c + shift``.

    Returns:
        (N,) float32.

    Examples:
        >>> after = torch.zeros(1, 3, 3); after[0, 0, 0] = 1.0
        >>> disk = torch.zeros(1, 3, 3, dtype=torch.bool); disk[0, 1, 1] = True
        >>> shifted_disk_mean(after, torch.zeros(1, 3, 3), disk, torch.tensor([[-1, -1]]))
        tensor([1.])
    """
    n, m = after.shape[0], after.shape[-1]
    rows = torch.arange(m, device=after.device)
    r = rows[None, :, None] + shift[:, 0, None, None]
    c = rows[None, None, :] + shift[:, 1, None, None]
    inside = (r >= 0) & (r < m) & (c >= 0) & (c < m)
    flat = (r.clamp(0, m - 1) * m + c.clamp(0, m - 1)).reshape(n, -1)
    moved = after.reshape(n, -1).gather(1, flat).reshape(n, m, m)
    values = torch.where(inside, moved, before)
    return (values * disk).sum((1, 2)) / disk.sum((1, 2))


class SEAReward(EnvTransform):
    """``r = eta_c * dCovP + eta_asc * asc_scale * dASC + eta_conf * c(goal)`` for each goal period.

    Card:

    - in keys: ``covp`` and ``asc_key`` (``ascc`` by default; ``ascp`` without completion) (N, 1) float32
      m^2; ``goal`` (N, 2) in [-1, 1]^2 (the period's action); ``agent_cell``, ``agent_local_cell`` (N, 2)
      int64 (their difference is the local map's corner on the full map); ``m_conf`` (N, M, M) float32
      unless ``conf_mode="off"``.
    - out keys: ``reward`` (N, 1) float32, the sum of ``r_cover``, ``r_asc``, ``r_conf`` (N, 1) float32,
      each term already weighted and scaled (logged as they are). The terms are observations, written 0 at
      reset.
    - runs: once per outer step and at reset; place it after ``ClosedLoopMultiAction`` and the
      completed-map metrics (:func:`~sea_torchrl.envs.make_env` does).
    - state: :class:`RewardState`, the metrics, the local map's corner and ``m_conf`` of each env at the
      start of its period, refreshed for the ``"_reset"`` envs. A transform after
      ``ClosedLoopMultiAction`` sees, in its step's input, the last inner step's values of keys written at
      every low-level step: ``next - input`` would miss the last step of each period, so the change is
      taken against this stored start.

    Terms, with ``a = area_scale`` reward units per m^2:

    - ``r_cover = eta_c * a * (CovP_end - CovP_start)``;
    - ``r_asc = eta_asc * asc_scale * a * (ASC_end - ASC_start)`` (the paper doubles dASCC: ``asc_scale``);
    - ``r_conf = eta_conf * conf_scale * c(goal)``, with ``c`` read from ``m_conf`` over the goal's disk
      (the cells within ``goal_radius`` cells of the goal's cell: the disk the controller aims at,
      :func:`~sea_torchrl.geometry.goal_disk`) by ``conf_mode``: ``uncertainty`` is ``1 - mean conf`` at
      the period's start (the default: the paper's text guides the agent toward uncertain areas);
      ``confidence`` is the mean confidence at the start, the paper's literal equation, which, since
      ``m_conf`` is 1 on observed cells, rewards goals on cells already seen; ``gain`` is the mean
      confidence at the period's end minus at its start, on the same full-map cells (cells that left the
      local window count as unchanged); ``off`` is 0.

    Args:
        eta_c, eta_asc, eta_conf: the paper's weights (0.6, 0.4, 0.4).
        asc_scale: factor of dASC (the paper's 2).
        area_scale: reward units per m^2 of the area terms.
        conf_scale: reward units per unit of ``c(goal)``.
        conf_mode: one of :data:`CONF_MODES`.
        goal_radius: cells, radius of the goal's disk (the controller's ``goal_radius / resolution``).
        asc_key: the accurate-coverage key: ``ascc`` (completed map) or ``ascp`` (projected map).

    Examples:
        >>> from sea_torchrl.config import CompletionConfig, EnvConfig, RunConfig
        >>> from sea_torchrl.envs import make_env
        >>> env = make_env(RunConfig(env=EnvConfig(num_envs=2, num_scenes=1),
        ...                          completion=CompletionConfig(enabled=True)))
        >>> td = env.rand_step(env.reset())["next"]
        >>> terms = td["r_cover"] + td["r_asc"] + td["r_conf"]
        >>> bool(torch.allclose(td["reward"], terms)), bool((td["r_cover"] >= 0).all())
        (True, True)
    """

    def __init__(
        self,
        *,
        eta_c: float = 0.6,
        eta_asc: float = 0.4,
        eta_conf: float = 0.4,
        asc_scale: float = 2.0,
        area_scale: float = 0.25,
        conf_scale: float = 3.0,
        conf_mode: str = "uncertainty",
        goal_radius: float = 0.0,
        asc_key: str = "ascc",
    ) -> None:
        for name, value in (
            ("eta_c", eta_c),
            ("eta_asc", eta_asc),
            ("eta_conf", eta_conf),
            ("asc_scale", asc_scale),
            ("area_scale", area_scale),
            ("conf_scale", conf_scale),
            ("goal_radius", goal_radius),
        ):
            if not (isinstance(value, int | float) and value >= 0):
                raise ValueError(f"{name} must be a number >= 0; got {value!r}")
        if conf_mode not in CONF_MODES:
            raise ValueError(f"conf_mode must be one of {CONF_MODES}; got {conf_mode!r}")
        if asc_key not in ("ascc", "ascp"):
            raise ValueError(f"asc_key must be 'ascc' or 'ascp'; got {asc_key!r}")
        in_keys = ["covp", asc_key, "agent_cell", "agent_local_cell"]  # and the action "goal", at steps
        if conf_mode != "off":
            in_keys.append("m_conf")
        super().__init__(in_keys=in_keys, out_keys=["reward", *TERMS])
        self.eta_c, self.eta_asc, self.eta_conf = float(eta_c), float(eta_asc), float(eta_conf)
        self.asc_scale, self.area_scale, self.conf_scale = (
            float(asc_scale),
            float(area_scale),
            float(conf_scale),
        )
        self.conf_mode, self.goal_radius, self.asc_key = conf_mode, float(goal_radius), asc_key

    # ------------------------------------------------------------------------------------------ state
    def _start(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        metrics = torch.cat([td.get("covp"), td.get(self.asc_key)], -1).to(torch.float64)
        corner = td.get("agent_cell") - td.get("agent_local_cell")
        m_conf = None if self.conf_mode == "off" else td.get("m_conf").to(torch.float32)
        return metrics, corner, m_conf

    def _allocate(self, tensordict_reset: TensorDictBase) -> RewardState:
        metrics, corner, m_conf = self._start(tensordict_reset)
        return RewardState(metrics.clone(), corner.clone(), None if m_conf is None else m_conf.clone())

    def _write_reset(
        self, state: RewardState, tensordict_reset: TensorDictBase, envs: torch.Tensor | None
    ) -> None:
        metrics, corner, m_conf = self._start(tensordict_reset)
        rows = selected(envs)
        state.previous[rows] = metrics[rows]
        state.corner[rows] = corner[rows]
        if m_conf is not None:
            state.m_conf[rows] = m_conf[rows]
        zero = torch.zeros_like(metrics[:, :1], dtype=torch.float32)
        for key in TERMS:
            tensordict_reset.set(key, zero.clone())

    def _write_step(
        self, state: RewardState, tensordict: TensorDictBase, next_tensordict: TensorDictBase
    ) -> None:
        metrics, corner, m_conf = self._start(next_tensordict)
        delta = (metrics - state.previous).to(torch.float32)  # (N, 2) m^2 over the period
        r_cover = self.eta_c * self.area_scale * delta[:, :1]
        r_asc = self.eta_asc * self.asc_scale * self.area_scale * delta[:, 1:]
        r_conf = (
            self.eta_conf
            * self.conf_scale
            * self.confidence_term(tensordict.get("goal"), state, m_conf, corner)[:, None]
        )
        next_tensordict.set("r_cover", r_cover)
        next_tensordict.set("r_asc", r_asc)
        next_tensordict.set("r_conf", r_conf)
        next_tensordict.set("reward", r_cover + r_asc + r_conf)
        state.previous.copy_(metrics)
        state.corner.copy_(corner)
        if m_conf is not None:
            state.m_conf.copy_(m_conf)

    def confidence_term(
        self,
        goal: torch.Tensor,
        state: RewardState,
        m_conf_end: torch.Tensor | None,
        corner_end: torch.Tensor,
    ) -> torch.Tensor:
        """``c(goal)`` of each env, (N,) float32 (module card), before the weights."""
        if self.conf_mode == "off":
            return torch.zeros(goal.shape[0], dtype=torch.float32, device=goal.device)
        start = state.m_conf
        disk = goal_disk(goal, start.shape[-1], self.goal_radius)
        before = (start * disk).sum((1, 2)) / disk.sum((1, 2))
        if self.conf_mode == "uncertainty":
            return 1.0 - before
        if self.conf_mode == "confidence":
            return before
        return shifted_disk_mean(m_conf_end, start, disk, state.corner - corner_end) - before

    # ------------------------------------------------------------------------------------------ specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for key in TERMS:
            observation_spec[key] = Unbounded(
                shape=(*observation_spec.shape, 1), dtype=torch.float32, device=observation_spec.device
            )
        return observation_spec

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        reward_spec["reward"] = Unbounded(
            shape=(*reward_spec.shape, 1), dtype=torch.float32, device=reward_spec.device
        )
        return reward_spec
