"""Progress reporting shared by long work at every level: a callback that takes the fraction
done, and the share of it that one part of the work reports through."""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[float], None]
"""Called with the fraction of the work done, in [0, 1]."""


def progress_span(progress: Progress | None, start: float, end: float) -> Progress | None:
    """``progress`` for one part of the work: a share ``f`` of that part reports
    ``start + (end - start) f`` (None when ``progress`` is None)."""
    if progress is None:
        return None
    report = progress

    def span(f: float) -> None:
        report(start + (end - start) * f)

    return span
