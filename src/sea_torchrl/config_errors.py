"""Bad config values as one line: ``env.num_envs: got 0; allowed: an int >= 1``.

Every config check in the package reads ``<field> must <rule>; got <value>`` (see
:func:`sea_torchrl.config.check`). :func:`parse_rule` splits such a message into the fields it names, what is
allowed and what was given; :class:`ConfigError` puts the key path in front, so that the command line
(:mod:`sea_torchrl.cli`) and ``--help`` (:mod:`sea_torchrl.config_help`) say the same thing.

Examples:
    >>> parse_rule("num_envs must be an int >= 1; got 0")
    Rule(subjects=('num_envs',), allowed='an int >= 1', got='0')
    >>> str(ConfigError("env", "num_envs must be an int >= 1; got 0", ["num_envs", "split"]))
    'env.num_envs: got 0; allowed: an int >= 1'
    >>> str(ConfigError("", "recipe.total_frames (100) must be a multiple of env.num_envs (3)", ["recipe"]))
    'recipe.total_frames: got 100; allowed: a multiple of env.num_envs (3)'
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import NamedTuple

_NAME = r"[A-Za-z_][\w.]*"
#: ``a, b and c (value) must be <rule>; got <value>``: the form of every config check's message.
_MUST = re.compile(
    rf"^(?P<subjects>{_NAME}(?:(?:, | and ){_NAME})*)(?: \((?P<value>[^)]*)\))? must (?P<rule>.+?)"
    r"(?:; got (?P<got>.+))?$",
    re.DOTALL,
)
#: How a rule starts -> how it reads after "allowed:" (``must be an int`` -> ``an int``).
_VERBS = (("be ", ""), ("all be ", "each "), ("lie in ", "in "), ("all lie in ", "each in "))
#: ``need <relation>; got <values>``: checks that relate several fields.
_NEED = re.compile(r"^need (?P<rule>.+?); got (?P<got>.+)$", re.DOTALL)


class Rule(NamedTuple):
    """What a check's message says: the fields it names, what is allowed, and the value given (or None)."""

    subjects: tuple[str, ...]
    allowed: str
    got: str | None


def parse_rule(message: str) -> Rule | None:
    """The :class:`Rule` of a check's message, or None when it does not read ``<field> must <rule>``."""
    if m := _MUST.match(message):
        subjects = tuple(re.split(r", | and ", m["subjects"]))
        rule = m["rule"]
        for verb, reads in _VERBS:
            if rule.startswith(verb):
                rule = reads + rule[len(verb) :]
                break
        return Rule(subjects, rule, m["got"] if m["got"] is not None else m["value"])
    if m := _NEED.match(message):
        return Rule(tuple(dict.fromkeys(re.findall(r"[A-Za-z_]\w*", m["rule"]))), m["rule"], m["got"])
    return None


def key_paths(node_path: str, subjects: Iterable[str], fields: Iterable[str]) -> list[str]:
    """Dotted key paths from the root of the subjects that are fields of the node at ``node_path`` (a
    subject may be written ``Class.field``) or already paths from the root (``recipe.optim.lr``)."""
    fields = set(fields)
    out = []
    for subject in subjects:
        name = subject.rsplit(".", 1)[-1]
        if name in fields:
            out.append(f"{node_path}.{name}" if node_path else name)
        elif "." in subject and not node_path:
            out.append(subject)
    return out


class ConfigError(ValueError):
    """A config value refused by its check, in one line: ``<key path>: got <value>; allowed: <rule>``.

    Attributes:
        key: the dotted path of the offending key (``env.num_envs``), or of its node when the message names
            no field of it; ``""`` at the root.
        message: the check's own message.
    """

    def __init__(self, node_path: str, message: str, fields: Iterable[str]) -> None:
        rule = parse_rule(message)
        keys = key_paths(node_path, rule.subjects, fields) if rule else []
        self.key = ", ".join(keys) or node_path
        self.message = message
        if keys and rule.got is not None:
            line = f"{self.key}: got {rule.got}; allowed: {rule.allowed}"
        elif keys:
            line = f"{self.key}: must {message.split(' must ', 1)[1]}"
        else:
            line = f"{node_path}: {message}" if node_path else message
        super().__init__(line)
