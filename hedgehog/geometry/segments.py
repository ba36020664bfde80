"""Vectorised segment primitives."""

from __future__ import annotations

import numpy as np


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the cross product of 2-vectors along the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def point_segment_distance(x: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Distance from points ``x`` to segments ``p0``-``p1`` (broadcast over leading axes)."""
    seg = p1 - p0
    rel = x - p0
    length2 = np.sum(seg * seg, axis=-1)
    t = np.where(length2 > 0, np.sum(rel * seg, axis=-1) / np.where(length2 > 0, length2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = p0 + t[..., None] * seg
    return np.sqrt(np.sum((x - closest) ** 2, axis=-1))


def ragged_arange(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Concatenation of ``arange(s, s + c)`` for every (s, c), and the row each element came from."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    row = np.repeat(np.arange(len(counts), dtype=np.int64), counts)
    if total == 0:
        return np.empty(0, dtype=np.int64), row
    offsets = np.cumsum(counts) - counts
    idx = np.arange(total, dtype=np.int64) - offsets[row] + np.asarray(starts, dtype=np.int64)[row]
    return idx, row
