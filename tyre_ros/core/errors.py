"""The project's exception type."""

from __future__ import annotations


class TyreRosError(ValueError):
    """Base of every tyre_ros error.

    Messages name the file (when there is one), the key or line, the value and the
    constraint that was broken, so that a user can fix the input without reading code.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None,
                 line: int | None = None) -> None:
        where = []
        if source:
            where.append(str(source) if line is None else f'{source}:{line}')
        elif line is not None:
            where.append(f'line {line}')
        if key:
            where.append(key)
        prefix = ': '.join(where)
        super().__init__(f'{prefix}: {message}' if prefix else message)
        self.source = source
        self.key = key
        self.line = line
        self.reason = message


class TyreModelError(TyreRosError):
    """A problem with tyre parameters, property files or model inputs."""
