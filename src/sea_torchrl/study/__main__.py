"""``python -m sea_torchrl.study [status] plan=<name> [budget=N] [seeds=[0,1,2]] [episodes=K]``."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from sea_torchrl.cli import command
from sea_torchrl.study.config import StudyConfig
from sea_torchrl.study.execute import run_plan
from sea_torchrl.study.status import status


def out_dir(cfg: StudyConfig) -> str | None:
    """The folder whose new files the command lists: the plan's results (none for status)."""
    return None if cfg.action == "status" else f"{cfg.results_dir}/{cfg.plan}"


@command("study", out_dir=out_dir)
def _study(cfg: StudyConfig) -> None:
    settings = cfg.settings()
    if cfg.action == "status":
        print(status(settings))
        return
    result = run_plan(settings)
    print(f"skipped (done): {len(result['skipped'])}, ran: {len(result['ran'])}")
    print(result["compare"] or "compare: not yet (some runs are not done)")
    print(status(settings))


def main(argv: Sequence[str] | None = None) -> None:
    """The command; a first word ``status`` means ``action=status``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["status"]:
        args = ["action=status", *args[1:]]
    _study(args)


if __name__ == "__main__":
    main()
