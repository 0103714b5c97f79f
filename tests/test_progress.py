"""``model.progress``: the share one part of the work reports through."""

from __future__ import annotations

import pytest

from forcegrasp.model.progress import progress_span


def test_span_maps_its_share_onto_its_part_of_the_bar() -> None:
    seen: list[float] = []
    span = progress_span(seen.append, 0.2, 0.7)
    assert span is not None
    for f in (0.0, 0.5, 1.0):
        span(f)
    assert seen == pytest.approx([0.2, 0.45, 0.7])


def test_spans_nest_and_none_stays_none() -> None:
    seen: list[float] = []
    outer = progress_span(seen.append, 0.5, 1.0)
    inner = progress_span(outer, 0.0, 0.5)
    assert inner is not None
    inner(1.0)
    assert seen == pytest.approx([0.75])
    assert progress_span(None, 0.0, 1.0) is None
