"""The problem collector of scene validation: :class:`SceneError` and :class:`_Problems`.

Every check of a scene adds ``(key_path, message)`` pairs to a :class:`_Problems` instead of
raising at the first, and one :class:`SceneError` lists them all (see :mod:`coupling.scene`).
The typed checks here word their messages for scene files (``must be a number, got '0.5 mm'
(str)``); the helpers normalise validated values in frozen dataclasses.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = ["SceneError"]


class SceneError(ValueError):
    """Every problem found in a scene, raised together before anything runs.

    Parameters
    ----------
    problems
        ``(key_path, message)`` pairs, e.g. ``("particles[2].diameter_m",
        "must be > 0, got -0.001")``.
    source
        Where the scene came from (a file name), for the message; optional.

    Attributes
    ----------
    problems : list of (str, str)
        The problems, in the order found.
    """

    def __init__(self, problems: Sequence[tuple[str, str]], source: str | None = None):
        self.problems = list(problems)
        self.source = source
        where = f" in {source}" if source else ""
        n = len(self.problems)
        lines = [f"{n} problem{'s' if n != 1 else ''}{where}:"]
        lines += [f"  {path}: {msg}" if path else f"  {msg}" for path, msg in self.problems]
        super().__init__("\n".join(lines))

    def prefixed(self, prefix: str) -> list[tuple[str, str]]:
        """The problems with ``prefix`` put before each key path."""
        return [(_join(prefix, path), msg) for path, msg in self.problems]


def _join(prefix: str, path: str) -> str:
    if not prefix:
        return path
    if not path:
        return prefix
    return prefix + path if path.startswith("[") else f"{prefix}.{path}"


class _Problems:
    """Collects ``(path, message)`` pairs; typed checks that return whether a value is usable."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def add(self, path: str, msg: str) -> None:
        self.items.append((path, msg))

    def raise_if_any(self) -> None:
        if self.items:
            raise SceneError(self.items)

    def exactly_one(self, first: str, first_value: Any, second: str, second_value: Any,
                    why: str = "") -> None:
        """A problem at ``first`` unless exactly one of two optional values is given (not
        None); ``why`` is put after the two names in the message."""
        if (first_value is None) == (second_value is None):
            given = "both" if first_value is not None else "neither"
            self.add(first, f"give exactly one of {first} and {second}{why}, got {given}")

    # -- typed checks; each returns True when the value has the right type (and is finite)
    def number(self, path: str, value: Any, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None,
               optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.add(path, f"must be a number, got {_show(value)}")
            return False
        if not math.isfinite(value):
            self.add(path, f"must be finite, got {value!r}")
            return False
        for bound, word in ((gt, ">"), (ge, ">="), (lt, "<"), (le, "<=")):
            if bound is not None and not _COMPARE[word](value, bound):
                self.add(path, f"must be {word} {bound:g}, got {value!r}")
                return False
        return True

    def integer(self, path: str, value: Any, *, ge: int | None = None,
                optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if isinstance(value, bool) or not isinstance(value, int):
            self.add(path, f"must be an integer, got {_show(value)}")
            return False
        if ge is not None and value < ge:
            self.add(path, f"must be an integer >= {ge}, got {value!r}")
            return False
        return True

    def boolean(self, path: str, value: Any) -> bool:
        if not isinstance(value, bool):
            self.add(path, f"must be true or false, got {_show(value)}")
            return False
        return True

    def string(self, path: str, value: Any, *, choices: Sequence[str] | None = None,
               optional: bool = False) -> bool:
        if value is None and optional:
            return False
        if not isinstance(value, str):
            self.add(path, f"must be a string, got {_show(value)}")
            return False
        if choices is not None and value not in choices:
            allowed = ", ".join(repr(c) for c in choices)
            self.add(path, f"unknown option {value!r} (allowed: {allowed})")
            return False
        if choices is None and not value.strip():
            self.add(path, "must be a non-empty string")
            return False
        return True

    def vector(self, path: str, value: Any, *, positive: bool = False) -> bool:
        if not isinstance(value, tuple | list) or len(value) != 3 or not all(
                type(v) is float or (isinstance(v, int | float) and not isinstance(v, bool))
                for v in value):
            self.add(path, f"must be a vector of 3 numbers [x, y, z], got {_show(value)}")
            return False
        if not all(map(math.isfinite, value)):
            self.add(path, f"must be finite, got {list(value)!r}")
            return False
        if positive and not all(v > 0 for v in value):
            self.add(path, f"every component must be > 0, got {list(value)!r}")
            return False
        return True


_COMPARE = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


def _show(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _floatify(obj: Any, names: Iterable[str], vectors: Iterable[str] = ()) -> None:
    """Normalise validated numbers to float and vectors to float tuples (frozen-safe)."""
    for name in names:
        v = getattr(obj, name)
        if type(v) is not float and isinstance(v, int | float) and not isinstance(v, bool):
            object.__setattr__(obj, name, float(v))
    for name in vectors:
        v = getattr(obj, name)
        if isinstance(v, tuple | list):
            object.__setattr__(obj, name, tuple(map(float, v)))
