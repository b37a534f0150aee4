"""The ``key=value`` argument parser of towerbench's non-Hydra sub-commands (a leaf module).

Every sub-command other than ``towerbench run`` (a Hydra app) reads its arguments with
:func:`parse_overrides`: values are typed by YAML rules (``2`` is an int, ``true`` a bool, ``[1,2]`` a
list, ``null`` None) and checked against the type of the key's default, so ``n=abc`` for an integer key
is a one-line :class:`~towerbench.errors.ConfigError` instead of a traceback further down. ``-h`` or
``--help`` raises :class:`HelpRequested` carrying the usage text; the console script prints it and exits 0.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from typing import Any

from towerbench.errors import ConfigError

HELP_FLAGS = ("-h", "--help")
#: Hydra's flag that prints a shell-completion script or answers a completion query.
COMPLETION_FLAGS = ("-sc", "--shell-completion")


class _Required:
    """Marker default of a key that must be given."""

    def __repr__(self) -> str:
        return "<required>"


#: Default of a key that has no default: leaving it out is a :class:`ConfigError`.
REQUIRED: Any = _Required()


class HelpRequested(Exception):  # noqa: N818 - a signal, not an error
    """``-h``/``--help`` was given: not an error; print :attr:`usage` and exit with status 0.

    Attributes:
        command: The sub-command's name, if the parser was told it.
        allowed: The keys and defaults the command takes.
        usage: The usage text (:func:`format_usage` of the two).
    """

    def __init__(self, command: str | None, allowed: Mapping[str, Any]) -> None:
        self.command = command
        self.allowed = dict(allowed)
        self.usage = format_usage(command, allowed)
        super().__init__(self.usage)


def wants_help(args: Sequence[str]) -> bool:
    """Whether ``args`` ask for help (``-h`` or ``--help`` anywhere)."""
    return any(a in HELP_FLAGS for a in args)


def _type_name(default: Any) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, (list, tuple)):
        return "list"
    if isinstance(default, dict):
        return "mapping"
    return "str" if isinstance(default, str) else "any"


def _format_value(value: Any) -> str:
    """``value`` as :func:`parse_overrides` reads it back (YAML flow style: ``null``, ``true``, ``[0,1]``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_format_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ",".join(f"{k}:{_format_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def format_usage(command: str | None, allowed: Mapping[str, Any]) -> str:
    """The usage text of a command taking the keys of ``allowed`` (with their defaults and types).

    Args:
        command: The sub-command name (``None``: a generic header).
        allowed: Keys and defaults, :data:`REQUIRED` for keys without a default.

    Returns:
        A multi-line usage text ending with a newline.
    """
    head = f"usage: towerbench {command}" if command else "usage:"
    lines = [f"{head} [key=value ...]" if allowed else head, ""]
    if allowed:
        lines.append("keys (YAML values: 2, 0.5, true, null, [1,2]):")
        width = max(len(k) for k in allowed)
        for key, default in allowed.items():
            if default is REQUIRED:
                lines.append(f"  {key:<{width}}  required")
            else:
                shown = _format_value(default)  # as it is typed: null, true, [1,2]
                lines.append(f"  {key:<{width}}  {_type_name(default):<7} default {shown}")
    else:
        lines.append("takes no arguments")
    return "\n".join(lines) + "\n"


def format_command(command: str, values: Mapping[str, Any], defaults: Mapping[str, Any] | None = None) -> str:
    """The ``towerbench <command> key=value ...`` line that reproduces ``values`` (for "Regenerate:" notes).

    Args:
        command: The sub-command.
        values: Keys and values, in the order to show them.
        defaults: Leave out the keys whose value equals their default here (``None``: show every key).

    Returns:
        One line; :func:`parse_overrides` reads its arguments back to ``values``.
    """
    shown = [
        f"{key}={_format_value(value)}"
        for key, value in values.items()
        if defaults is None or key not in defaults or defaults[key] != value
    ]
    return " ".join(["towerbench", command, *shown])


def _check_type(key: str, value: Any, default: Any, nullable: bool) -> Any:
    """``value`` checked against the type of ``default`` (ints widen to floats); returns the value to use."""
    if value is None:
        if nullable:
            return None
        raise ConfigError(f"{key}=null: {key} needs a value ({_type_name(default)})")
    if default is None or default is REQUIRED or isinstance(default, str):
        return value  # untyped, or a string key that also takes numbers (e.g. query=test_b | 3)
    expected = _type_name(default)
    ok = {
        "bool": isinstance(value, bool),
        "int": isinstance(value, int) and not isinstance(value, bool),
        "float": isinstance(value, (int, float)) and not isinstance(value, bool),
        "list": isinstance(value, list),
        "mapping": isinstance(value, dict),
    }.get(expected, True)
    if not ok:
        raise ConfigError(f"{key}={value!r}: {key} must be {'an' if expected == 'int' else 'a'} {expected}")
    return float(value) if expected == "float" else value


def parse_overrides(
    args: Sequence[str],
    allowed: Mapping[str, Any],
    *,
    command: str | None = None,
    nullable: Collection[str] = (),
) -> dict[str, Any]:
    """Parse ``key=value`` arguments against the allowed keys and their defaults.

    Args:
        args: The command-line arguments after the sub-command.
        allowed: Keys and defaults; :data:`REQUIRED` marks a key that must be given. A given value must
            match the type of the default (bool, int, float — an int is taken as a float —, list,
            mapping); keys whose default is ``None`` or a string take any value.
        command: The sub-command's name, for the usage text.
        nullable: Keys that also accept ``null`` (keys whose default is ``None`` always do).

    Returns:
        The defaults updated with the given values.

    Raises:
        HelpRequested: ``-h`` or ``--help`` is among ``args``.
        ConfigError: A malformed argument, an unknown or missing key, or a value of the wrong type.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if wants_help(args):
        raise HelpRequested(command, allowed)
    bad = [a for a in args if "=" not in a or a.startswith("=")]
    if bad:
        raise ConfigError(f"malformed argument(s) {bad}: expected key=value")
    counts = Counter(a.split("=", 1)[0] for a in args)
    dup = sorted(k for k, n in counts.items() if n > 1)
    if dup:
        raise ConfigError(f"key(s) given more than once: {dup}")
    try:
        given = OmegaConf.to_container(OmegaConf.from_dotlist(list(args)))
    except OmegaConfBaseException as err:
        first = next((ln for ln in str(err).splitlines() if ln.strip()), type(err).__name__)
        raise ConfigError(f"malformed argument(s) {list(args)}: {first}") from err
    assert isinstance(given, dict)
    unknown = set(given) - set(allowed)
    if unknown:
        raise ConfigError(f"unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    out = dict(allowed)
    for key, value in given.items():
        default = allowed[key]
        out[key] = _check_type(key, value, default, nullable=default is None or key in nullable)
    missing = [k for k, v in out.items() if v is REQUIRED]
    if missing:
        raise ConfigError(f"missing required key(s): {missing}")
    return out
