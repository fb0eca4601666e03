"""The study's plans: which methods, training seeds, budget and episodes a table is made of.

A :class:`Plan` is declared here, in code, so that every row's overrides sit in one reviewed place;
``python -m sea_torchrl.study plan=<name>`` runs one (``budget=``, ``seeds=``, ``episodes=`` override its
defaults from the command line). A :class:`Method` is either trained (``recipe`` set: ``train
recipe=<recipe>`` with its ``overrides``, then ``evaluate policy=<policy> checkpoint=<run>/policy.pt``) or a
control (no recipe: evaluated only). SEA's Table II ablations are overrides of ``recipe=sac``.

Examples:
    >>> plan = PLANS["table2"]
    >>> [m.name for m in plan.methods][:3], plan.split, plan.baseline
    (['sea', 'sea_no_cover', 'sea_no_asc'], 'test', 'sea')
    >>> PLANS["tune_semexp"].split, len(PLANS["tune_semexp"].methods) <= MAX_TUNING_CONFIGS
    ('val', True)
"""

from __future__ import annotations

from dataclasses import dataclass

#: The most configurations a tuning plan may try per method (issue 16: the same tuning budget for all).
MAX_TUNING_CONFIGS = 4
#: Default budget of a training run, low-level env-steps (issue 16: 200k).
DEFAULT_BUDGET = 200_000
#: What every evaluation of a plan shares: completion on (CovC / ASCC for every row, never feeding a
#: baseline's decisions) and the batch of envs evaluate runs.
EVAL_OVERRIDES: tuple[str, ...] = ("completion.enabled=true", "env.num_envs=10")


@dataclass(frozen=True)
class Method:
    """One row of a table.

    Attributes:
        name: the row's name (its folder ``results/<plan>/<name>/`` and its ``method`` in compare).
        policy: ``evaluate``'s ``policy=`` for it.
        recipe: ``train``'s ``recipe=``; "" for a control, which is only evaluated.
        overrides: ``train`` overrides of this row (``reward.eta_c=0``, ``recipe.optim.lr=1e-4``).
        eval_overrides: ``evaluate`` overrides of this row only (``gain=semantic``).
    """

    name: str
    policy: str
    recipe: str = ""
    overrides: tuple[str, ...] = ()
    eval_overrides: tuple[str, ...] = ()

    @property
    def trained(self) -> bool:
        return bool(self.recipe)


@dataclass(frozen=True)
class Plan:
    """A declared study: every method x every seed, trained at ``budget`` env-steps, evaluated on ``split``.

    Attributes:
        name: ``plan=<name>``; its results go to ``results/<name>/``.
        methods: the rows.
        seeds: training seeds (a control is evaluated once per seed too: its random choices are seeded).
        budget: low-level env-steps per training run.
        split: ``test`` for the tables (evaluated with ``final=true``), ``val`` for tuning and smoke plans.
        episodes: episodes of the split's episode file per evaluation.
        baseline: the method the others are compared with (``compare baseline=``).
        train_overrides: ``train`` overrides shared by every trained row.
        eval_overrides: ``evaluate`` overrides shared by every row.
    """

    name: str
    methods: tuple[Method, ...]
    seeds: tuple[int, ...] = (0, 1, 2)
    budget: int = DEFAULT_BUDGET
    split: str = "test"
    episodes: int = 100
    baseline: str = "sea"
    train_overrides: tuple[str, ...] = ()
    eval_overrides: tuple[str, ...] = EVAL_OVERRIDES

    def method(self, name: str) -> Method:
        for m in self.methods:
            if m.name == name:
                return m
        raise ValueError(f"plan {self.name} has no method {name!r}; it has {[m.name for m in self.methods]}")


SEA = Method("sea", policy="sac", recipe="sac")
SEMEXP = Method("semexp", policy="semexp", recipe="semexp")
IMPACT = Method("impact", policy="impact", recipe="impact")
#: The controls of Table I: no learning, evaluated only.
CONTROLS = (
    Method("random", policy="random"),
    Method("nearest_frontier", policy="nearest_frontier"),
    Method("utility_frontier", policy="utility_frontier"),
    Method("confidence_frontier", policy="confidence_frontier"),
    Method("mapex", policy="mapex"),
    Method("pipe", policy="pipe"),
)
#: SEA's Table II ablations, each a config override of recipe=sac (the keys exist: RewardConfig, and
#: recipe.policy of SACRecipe).
ABLATIONS = (
    Method("sea_no_cover", policy="sac", recipe="sac", overrides=("reward.eta_c=0",)),
    Method("sea_no_asc", policy="sac", recipe="sac", overrides=("reward.eta_asc=0",)),
    Method("sea_no_conf", policy="sac", recipe="sac", overrides=("reward.eta_conf=0",)),
    Method("sea_no_cmplt", policy="sac", recipe="sac", overrides=("recipe.policy.use_cmplt=false",)),
    Method("sea_no_conf_input", policy="sac", recipe="sac", overrides=("recipe.policy.use_conf=false",)),
    Method("sea_conf_literal", policy="sac", recipe="sac", overrides=("reward.conf_mode=confidence",)),
)


def _tuning(name: str, base: Method, variants: tuple[tuple[str, ...], ...]) -> Plan:
    """A tuning plan: ``base`` under each override set (at most :data:`MAX_TUNING_CONFIGS`), 1 seed, val."""
    if len(variants) > MAX_TUNING_CONFIGS:
        raise ValueError(f"{name}: {len(variants)} configurations; a tuning plan tries at most "
                         f"{MAX_TUNING_CONFIGS} per method")
    methods = tuple(
        Method(f"{base.name}_{i}", policy=base.policy, recipe=base.recipe, overrides=base.overrides + v)
        for i, v in enumerate(variants)
    )
    return Plan(name, methods, seeds=(0,), split="val", episodes=50, baseline=methods[0].name)


PLANS: dict[str, Plan] = {
    "table1": Plan("table1", (SEA, SEMEXP, IMPACT, *CONTROLS)),
    "table2": Plan("table2", (SEA, *ABLATIONS)),
    "tune_sea": _tuning("tune_sea", SEA, (
        (), ("recipe.optim.lr=1e-4",), ("recipe.optim.alpha_init=0.05",), ("recipe.optim.gamma=0.9",))),
    "tune_semexp": _tuning("tune_semexp", SEMEXP, (
        (), ("recipe.optim.lr=1e-4",), ("recipe.optim.lr=2.5e-4",), ("recipe.optim.entropy_coeff=0.01",))),
    "tune_impact": _tuning("tune_impact", IMPACT, (
        (), ("recipe.optim.lr=1e-4",), ("recipe.impact.coeff=0.05",), ("recipe.impact.cell_size=0.5",))),
    # The default test's plan: a trained row and a control, 1 seed, 200 env-steps, 2 val episodes, tiny maps.
    "smoke": Plan(
        "smoke",
        (Method("semexp", policy="semexp", recipe="semexp",
                overrides=("recipe.rollout=2", "recipe.policy.grid=32", "recipe.policy.hidden=32",
                           "recipe.eval_episodes=2")),
         Method("random", policy="random")),
        seeds=(0,), budget=200, split="val", episodes=2, baseline="semexp",
        train_overrides=("env.num_envs=2", "env.num_scenes=1", "env.max_steps=50",
                         "mapping.map_size=256", "mapping.local_size=64"),
        eval_overrides=("env.num_envs=2", "env.max_steps=50", "mapping.map_size=256",
                        "mapping.local_size=64"),
    ),
}
