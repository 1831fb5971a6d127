"""Exceptions of the radiosity package.

Every error of the core library arrives as one of these (the table is in
``crates/radiosity-py/src/errors.rs``); a bad argument is also a ``ValueError``, an output that
cannot be written an ``OSError``. Ctrl-C during a long call raises ``KeyboardInterrupt``.
"""

from __future__ import annotations

__all__ = [
    "Error",
    "SceneError",
    "SceneFileError",
    "UnknownSceneError",
    "UnknownNameError",
    "InvalidArgumentError",
    "TooLargeError",
    "OutputError",
]


class Error(Exception):
    """Base of every radiosity error (a Rust panic, a bug, also arrives as this)."""


class SceneError(Error):
    """A scene file is malformed or breaks the physics; ``file`` and ``line`` (1-based, 0 when
    the problem is not tied to a line) say where."""

    file: str = ""
    line: int = 0


class SceneFileError(SceneError, OSError):
    """A scene file could not be read from disk."""


class UnknownSceneError(SceneError, ValueError):
    """Neither a file nor a built-in scene name; ``valid`` lists the built-in names."""

    name: str = ""
    valid: list[str] = []


class UnknownNameError(Error, ValueError):
    """A method, solver, preset or option name that does not exist; ``valid`` lists the valid
    names."""

    kind: str = ""
    name: str = ""
    valid: list[str] = []


class InvalidArgumentError(Error, ValueError):
    """An argument out of its range, an array of the wrong shape, a value that is not finite."""


class TooLargeError(Error, MemoryError):
    """The computation would need more memory than its limit allows."""


class OutputError(Error, OSError):
    """An output file could not be written (the destination is left as it was); ``path``."""

    path: str = ""
