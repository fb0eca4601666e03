"""The study (issue 16): declared plans of methods x training seeds x budget, run resumably, then compared.

``python -m sea_torchrl.study plan=table1`` runs a plan (:mod:`~sea_torchrl.study.execute`), skipping the
runs whose small outputs are already under ``results/<plan>/`` and resuming interrupted ones from their
``state.pt``; ``python -m sea_torchrl.study status plan=table1`` prints what is done, running and to do,
and the time left at the measured rate (:mod:`~sea_torchrl.study.status`). Plans are declared in
:mod:`~sea_torchrl.study.plans`, folders and run states in :mod:`~sea_torchrl.study.folders`; docs/study.md.
"""

from sea_torchrl.study.config import StudyConfig
from sea_torchrl.study.execute import Settings, compare_plan, run_one, run_plan
from sea_torchrl.study.folders import RunSpec, run_state
from sea_torchrl.study.plans import PLANS, Method, Plan
from sea_torchrl.study.status import status

__all__ = [
    "PLANS",
    "Method",
    "Plan",
    "RunSpec",
    "Settings",
    "StudyConfig",
    "compare_plan",
    "run_one",
    "run_plan",
    "run_state",
    "status",
]
