"""Builders for small hand-made KITTI frames used by the evaluator's tests."""

from __future__ import annotations

from roadsight.formats.kitti_object import ObjectLabels


def gt(kind: str, box: tuple[float, float, float, float], truncated: float = 0.0,
       occluded: int = 0) -> list:
    """A label_2 row (15 fields); DontCare gets the placeholders."""
    if kind == "DontCare":
        return [kind, -1, -1, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10]
    return [kind, truncated, occluded, -1.0, *box, 1.5, 1.6, 3.9, 1.0, 1.5, 20.0, 0.0]


def det(kind: str, box: tuple[float, float, float, float], score: float) -> list:
    """A result row (16 fields, placeholders for what a 2D detector does not estimate)."""
    return [kind, -1, -1, -10, *box, -1, -1, -1, -1000, -1000, -1000, -10, score]


def labels(*rows: list) -> ObjectLabels:
    return ObjectLabels.from_rows(rows) if rows else ObjectLabels.empty()


def results(*rows: list) -> ObjectLabels:
    return ObjectLabels.from_rows(rows, with_score=True) if rows else ObjectLabels.empty(True)
