"""The command line of every entry point: hydra ``key=value`` overrides, one-line errors, ``--help``.

An entry point is a function of its checked config that :func:`command` makes a command::

    @command("evaluate")
    def main(cfg: EvaluateConfig) -> None:
        print(run(cfg))

What every ``python -m sea_torchrl.<entry> [key=value ...]`` then does:

- composes ``recipes/<entry>.yaml`` with the overrides; a key the config does not have is refused, with or
  without ``+``, naming the nearest keys ("did you mean"); ``+key=value`` on a key it has just sets it;
- checks every value (:func:`~sea_torchrl.config.to_config`) before any work;
- runs in the current folder: no ``outputs/<date>/<time>/`` folder, ``.hydra`` folder or log file unless
  asked (``hydra.run.dir=DIR``, ``hydra.output_subdir=.hydra``, ``hydra/job_logging=default``);
- refuses bad input (config values, scene, checkpoint and episode files) in one line on stderr,
  ``error: <key path or file>: <what is wrong>; allowed: <...>``, with exit status 2 and no traceback;
  ``--debug`` or ``SEA_DEBUG=1`` shows the traceback; any other exception shows its own;
- ``--help`` lists every key with its doc, type, default and allowed values
  (:mod:`sea_torchrl.config_help`);
- ends by printing the files it wrote under its ``out_dir``.

Examples:
    >>> import sea_torchrl.bench  # registers the bench config's schema
    >>> main = command("bench", out_dir=lambda cfg: None)(lambda cfg: print(cfg.suite))
    >>> main(["suite=render", "--debug"])
    render
    >>> main(["suit=render"])
    Traceback (most recent call last):
    ...
    SystemExit: 2
"""

from __future__ import annotations

import difflib
import functools
import importlib.resources
import linecache
import os
import re
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import hydra
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from sea_torchrl.config import to_config
from sea_torchrl.config_errors import ConfigError

#: Exit status of a refused command line or input file (argparse's, and most tools').
USAGE_EXIT = 2
#: Environment variable that, set to anything but ``""`` or ``0``, shows tracebacks as ``--debug`` does.
DEBUG_ENV = "SEA_DEBUG"
#: The package holding every entry point's hydra config (``recipes/`` in the repository).
CONFIG_MODULE = "sea_torchrl.recipes"
#: Hydra settings the package sets unless the command line does: run in the current folder, and write no
#: ``.hydra`` folder and no log file (every entry point writes its own outputs to its ``out_dir``).
QUIET_HYDRA: dict[str, str] = {
    "hydra.run.dir": ".",
    "hydra.output_subdir": "null",
    "hydra/job_logging": "disabled",
}
_PACKAGE_DIR = Path(__file__).resolve().parent
#: Hydra's flags that take a value (``--cfg job``): what follows them is not an override.
_VALUE_FLAGS = ("--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
                "--config-dir", "-cd", "--experimental-rerun")


class UsageError(Exception):
    """A refused command line, in one line (printed as ``error: <line>``)."""


class MissingGroup(UsageError):
    """A config group that has no default and was not given (``train`` without ``recipe=``)."""

    def __init__(self, group: str, options: list[str]) -> None:
        self.group, self.options = group, options
        super().__init__(f"{group}: missing ({group}=<name>); allowed: one of {', '.join(options)}")


def default_out_dir(cfg: Any) -> str | None:
    """The folder an entry point writes to: its config's ``out_dir`` (None when it has none)."""
    return getattr(cfg, "out_dir", None) or None


def command(
    config_name: str, out_dir: Callable[[Any], str | None] = default_out_dir
) -> Callable[[Callable[[Any], object]], Callable[..., None]]:
    """Make ``body(checked_config)`` the command ``python -m <module> [key=value ...]`` (module docstring).

    Args:
        config_name: the entry point's config, ``recipes/<config_name>.yaml``.
        out_dir: the folder a checked config writes to, whose new files the command lists at the end (None:
            lists nothing).

    Returns:
        A decorator; the command it returns takes ``argv`` (default ``sys.argv[1:]``).
    """

    def wrap(body: Callable[[Any], object]) -> Callable[..., None]:
        @functools.wraps(body)
        def main(argv: Sequence[str] | None = None) -> None:
            run_command(config_name, body, out_dir, list(sys.argv[1:] if argv is None else argv))

        return main

    return wrap


def run_command(
    config_name: str, body: Callable[[Any], object], out_dir: Callable[[Any], str | None], args: list[str]
) -> None:
    """Parse ``args``, check them, run ``body`` under hydra; see the module docstring."""
    debug = "--debug" in args or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    args = [a for a in args if a != "--debug"]
    try:
        if "--help" in args or "-h" in args:
            from sea_torchrl.config_help import help_text

            print(help_text(config_name, body.__module__, [a for a in args if a not in ("--help", "-h")]))
            return
        flags, overrides = split_flags(args)
        overrides = check_overrides(config_name, overrides, compose_all=not {"-m", "--multirun"} & set(flags))
    except Exception as err:
        _handle(err, debug)
        raise

    def task(cfg: DictConfig) -> None:
        try:
            checked = to_config(cfg)
            folder = out_dir(checked)
            before = _files(folder)
            body(checked)
            report_written(folder, before)
        except Exception as err:
            _handle(err, debug)
            raise

    settings = {**QUIET_HYDRA, "hydra.job.name": config_name}  # a log asked for is <entry>.log
    quiet = [f"{k}={v}" for k, v in settings.items() if not any(o.split("=")[0] == k for o in overrides)]
    app = hydra.main(config_path=f"pkg://{CONFIG_MODULE}", config_name=config_name, version_base="1.3")(task)
    saved_argv, saved_full = sys.argv, os.environ.get("HYDRA_FULL_ERROR")
    sys.argv = [saved_argv[0] if saved_argv else config_name, *flags, *overrides, *quiet]
    if debug:
        os.environ["HYDRA_FULL_ERROR"] = "1"  # hydra's whole traceback, not its trimmed one
    try:
        app()
    finally:
        sys.argv = saved_argv
        if debug and saved_full is None:
            del os.environ["HYDRA_FULL_ERROR"]


def split_flags(args: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(hydra flags with their values, key=value overrides)`` of a command line."""
    flags, overrides, i = [], [], 0
    while i < len(args):
        if args[i].startswith("-"):
            takes_value = args[i] in _VALUE_FLAGS and i + 1 < len(args)
            flags.extend(args[i : i + 1 + takes_value])
            i += 1 + takes_value
        else:
            overrides.append(args[i])
            i += 1
    return flags, overrides


# ------------------------------------------------------------------------------------------- overrides
@functools.cache
def config_groups() -> dict[str, list[str]]:
    """The package's config groups and their options: ``recipes/<group>/<option>.yaml`` (``recipe`` ->
    ``completion, sac, sac_hour``; ``env`` -> ``indoor``). Read from the folder, as hydra's own lookup of
    a group's options costs most of a second each."""
    root = importlib.resources.files(CONFIG_MODULE)
    return {
        d.name: sorted(f.name.removesuffix(".yaml") for f in d.iterdir() if f.name.endswith(".yaml"))
        for d in sorted(root.iterdir(), key=lambda d: d.name)
        if d.is_dir() and not d.name.startswith(("_", "."))
    }


@contextmanager
def config_module() -> Iterator[Any]:
    """Hydra initialised on the package's configs (``recipes/``) for composing; its config loader."""
    GlobalHydra.instance().clear()
    with initialize_config_module(CONFIG_MODULE, version_base="1.3"):
        yield GlobalHydra.instance().config_loader()


def compose_config(config_name: str, overrides: Sequence[str]) -> DictConfig:
    """``recipes/<config_name>.yaml`` composed with ``overrides`` (hydra initialised by the caller).

    Raises:
        UsageError: one line naming the key or config group and what is allowed.
    """
    try:
        return compose(config_name=config_name, overrides=list(overrides))
    except HydraException as err:
        cause = err.__cause__
        if isinstance(cause, OmegaConfBaseException) and getattr(cause, "full_key", None):
            raise UsageError(_value_problem(cause)) from None
        raise _group_problem(str(err)) from None


def check_overrides(config_name: str, overrides: Sequence[str], compose_all: bool = True) -> list[str]:
    """The overrides hydra should get: each key checked against the config's keys, ``+`` dropped.

    Args:
        config_name: the entry point's config.
        overrides: ``key=value`` (``+key=value``, ``++key=value``, ``group=option``, ``hydra.*``) strings.
        compose_all: also compose the config with all of them (wrong types, bad group options): off for
            sweeps (``-m``), whose values hydra expands per job.

    Raises:
        UsageError: an unknown key (with the nearest known ones), a value of the wrong type, a config group
            not given or given an option it does not have.
    """
    try:
        parsed = OverridesParser.create().parse_overrides(list(overrides))
    except HydraException as err:
        raise UsageError(" ".join(str(err).split())) from None
    with config_module():
        groups = [o for o in parsed if o.key_or_group in config_groups()]
        chosen = [o.input_line for o in groups if not o.is_sweep_override()]
        known = config_keys(compose_config(config_name, chosen))
        out = []
        for o in parsed:
            if o.is_hydra_override() or o in groups or o.is_delete():
                out.append(o.input_line)
                continue
            if not is_known(o.key_or_group, known):
                raise UsageError(unknown_key(o.key_or_group, known))
            out.append(o.input_line.lstrip("+"))  # +key / ++key on a key the config has: set it
        if compose_all:
            compose_config(config_name, out)
    return out


def config_keys(cfg: DictConfig, prefix: str = "") -> dict[str, Any]:
    """Every dotted key path of a composed config (nodes and leaves) -> its node."""
    out: dict[str, Any] = {}
    for key in cfg:
        node = cfg._get_node(key)
        path = f"{prefix}{key}"
        out[path] = node
        if isinstance(node, DictConfig) and not node._is_missing() and not node._is_none():
            out.update(config_keys(node, path + "."))
    return out


def is_known(key: str, known: dict[str, Any]) -> bool:
    """Whether ``key`` is a key of the config, or lies inside a list or plain dict node of it."""
    if key in known:
        return True
    parts = key.split(".")
    for i in range(len(parts) - 1, 0, -1):
        node = known.get(".".join(parts[:i]))
        if node is not None:
            return not isinstance(node, DictConfig) or OmegaConf.get_type(node) is dict
    return False


def unknown_key(key: str, known: dict[str, Any]) -> str:
    """The refusal of an unknown key, with up to three near keys of the config."""
    leaves = [k for k, node in known.items() if not isinstance(node, DictConfig)]
    name = key.rsplit(".", 1)[-1]
    names = {k.rsplit(".", 1)[-1] for k in leaves}
    near = [k for k in leaves if k.rsplit(".", 1)[-1] == name]  # num_envs -> env.num_envs
    near += difflib.get_close_matches(key, leaves, n=3, cutoff=0.75)
    near += [k for n in difflib.get_close_matches(name, names, n=2, cutoff=0.75) for k in leaves
             if k.rsplit(".", 1)[-1] == n]
    near = list(dict.fromkeys(near))[:3]
    hint = f"; did you mean {' or '.join(near)}?" if near else ""
    return f"{key}: no such key{hint} (--help lists every key)"


def _group_problem(text: str) -> UsageError:
    """One line for hydra's messages about config groups (``recipe=`` missing, or an unknown option)."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if m := re.search(r"You must specify '([^']+)'", text):
        return MissingGroup(m[1], lines[2:])
    if m := re.search(r"Could not find '([^']+)/([^']+)'", text):
        options = []
        if "Available options" in text:
            start = next(i for i, line in enumerate(lines) if line.startswith("Available options")) + 1
            options = [line for line in lines[start:] if not line.startswith(("Config search", "provider="))]
        return UsageError(f"{m[1]}: got {m[2]!r}; allowed: one of {', '.join(options)}")
    return UsageError(" ".join(text.split()))


def _value_problem(err: OmegaConfBaseException) -> str:
    """One line for a value OmegaConf refused (a wrong type): the key, the value, the declared type."""
    from dataclasses import fields, is_dataclass

    key, value = err.full_key, err.value
    owner, name = getattr(err, "object_type", None), key.rsplit(".", 1)[-1]
    declared = {f.name: f.type for f in fields(owner)} if owner and is_dataclass(owner) else {}
    if name in declared:
        return f"{key}: got {value!r}; allowed: {declared[name]}"
    return f"{key}: {str(err.msg).splitlines()[0] if err.msg else type(err).__name__}"


# ---------------------------------------------------------------------------------------------- errors
def is_input_error(err: BaseException) -> bool:
    """Whether ``err`` is the package refusing its input: a config check, a refused command line, a missing
    file, or a ValueError / TypeError raised by a ``raise`` statement of the package's own code (a check
    naming the file or value); anything else is a bug or an unexpected failure, and keeps its traceback."""
    if isinstance(err, (UsageError, ConfigError, FileNotFoundError, IsADirectoryError, NotADirectoryError)):
        return True
    if not isinstance(err, (ValueError, TypeError)) or err.__traceback__ is None:
        return False
    tb = err.__traceback__
    while tb.tb_next is not None:
        tb = tb.tb_next
    file = Path(tb.tb_frame.f_code.co_filename)
    statement = linecache.getline(str(file), tb.tb_lineno).lstrip()
    return file.is_relative_to(_PACKAGE_DIR) and statement.startswith("raise ")


def error_line(err: BaseException) -> str:
    """``error: <what>`` in one line."""
    if isinstance(err, OSError) and err.filename is not None:
        text = f"{err.filename}: {err.strerror or type(err).__name__}"
    else:
        text = str(err) or type(err).__name__
    return "error: " + " ".join(text.split())


def _handle(err: BaseException, debug: bool) -> None:
    """Exit with :data:`USAGE_EXIT` and one line for an input error (unless ``debug``); else return."""
    if not debug and is_input_error(err):
        print(error_line(err), file=sys.stderr)
        sys.exit(USAGE_EXIT)


# --------------------------------------------------------------------------------------------- outputs
def _files(folder: str | None) -> dict[Path, tuple[int, int, int]]:
    """Every file under ``folder`` -> (inode, size, mtime in ns): what changed is what a run wrote."""
    if not folder or not Path(folder).is_dir():
        return {}
    out = {}
    for path in Path(folder).rglob("*"):
        if path.is_file():
            st = path.stat()
            out[path] = (st.st_ino, st.st_size, st.st_mtime_ns)
    return out


def written(folder: str | None, before: dict[Path, tuple[int, int, int]]) -> list[Path]:
    """The files under ``folder`` that are new or changed since ``before`` (:func:`_files`), sorted."""
    return sorted(p for p, stat in _files(folder).items() if before.get(p) != stat)


def report_written(folder: str | None, before: dict[Path, tuple[int, int, int]]) -> None:
    """Print the files a run wrote under ``folder``: each file directly in it, and per subfolder a count."""
    paths = written(folder, before)
    if not paths:
        return
    root = Path(folder)
    top = [p for p in paths if p.parent == root]
    counts: dict[Path, int] = {}
    for p in paths:
        if p.parent != root:
            sub = root / p.relative_to(root).parts[0]
            counts[sub] = counts.get(sub, 0) + 1
    print(f"wrote {len(paths)} file{'s' * (len(paths) != 1)} in {root}:")
    for p in top:
        print(f"  {p}")
    for sub, n in counts.items():
        print(f"  {sub}/ ({n} file{'s' * (n != 1)})")
