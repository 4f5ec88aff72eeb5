"""The one exception family that vlmnav raises for bad input.

Every error a user can cause (a malformed map, a robot inside a wall, a bad
setting) is a :class:`VlmnavError`, whose message names the problem. Callers
that want to tell causes apart can catch the subclasses.
"""

from __future__ import annotations

from pathlib import Path


class VlmnavError(Exception):
    """Base class of every error vlmnav raises on purpose."""


class MapError(VlmnavError, ValueError):
    """A map, a map file or a map message is malformed or inconsistent."""


class PoseError(VlmnavError, ValueError):
    """A robot, start or goal position is outside the map or inside an obstacle."""


class ConfigError(VlmnavError, ValueError):
    """A settings file or value is invalid."""


class BackendError(VlmnavError):
    """A VLM backend is misconfigured (unknown provider, missing optional extra, ...)."""


def missing_extra(package: str, extra: str) -> BackendError:
    """Error to raise when an optional dependency is not installed.

    >>> str(missing_extra("anthropic", "anthropic"))
    "the 'anthropic' package is not installed; install it with: pip install 'vlmnav[anthropic]'"
    """
    return BackendError(
        f"the {package!r} package is not installed; install it with: pip install 'vlmnav[{extra}]'"
    )


def yaml_problem(exc: Exception) -> str:
    """A PyYAML error's message of several lines, as one: the problem and where.

    >>> import yaml
    >>> try:
    ...     yaml.safe_load("vlm:\\n  samples: [1\\n")
    ... except yaml.YAMLError as exc:
    ...     print(yaml_problem(exc))
    expected ',' or ']', but got '<stream end>' at line 3, column 1
    """
    problem, mark = getattr(exc, "problem", None), getattr(exc, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} at line {mark.line + 1}, column {mark.column + 1}"
    return " ".join(str(exc).split())


def require_file(path, where: str) -> None:
    """Raise :class:`MapError` ``"{where} does not exist"`` unless ``path`` is a file
    (``"{where} is a folder, not a file"`` for a folder; ``"{where} cannot be opened: ..."``
    when the system cannot even look: a name too long).
    """
    try:
        found, folder = Path(path).is_file(), Path(path).is_dir()
    except OSError as exc:
        raise MapError(f"{where} cannot be opened: {exc.strerror or exc}") from None
    if folder:
        raise MapError(f"{where} is a folder, not a file")
    if not found:
        raise MapError(f"{where} does not exist")
