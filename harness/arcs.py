"""Paths made of constant-curvature arcs: the exact geometry, and how a simulator says it
makes such paths.

A simulator whose control is a sequence of curvatures, each held for ``segment_length``
metres from a start pose, may expose ``arcs`` (an :class:`ArcPaths`). A heuristic can then
compute its paths itself, e.g. path-clearance's tabulation shares the arcs common to many
configurations, without knowing the simulator's class. The built-in ``diff-drive`` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def local_arcs(kappa: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact displacement (dx, dy) in the arc's own frame after travel ``s``, for each
    curvature: arrays of shape ``(len(kappa), len(s))``."""
    k = np.asarray(kappa, dtype=np.float64)[:, None]
    s = np.asarray(s, dtype=np.float64)[None, :]
    ks = k * s
    dx = s * np.sinc(ks / np.pi)
    half = np.sinc(ks / (2.0 * np.pi))
    dy = 0.5 * ks * s * half * half
    return dx, dy


@dataclass(frozen=True)
class ArcPaths:
    """How a simulator's rollouts are made: ``ndim`` arcs from ``start``.

    Control j is the curvature (rad/m) of arc j, held for ``segment_length`` m; each arc is
    sampled at ``s_local`` (travel within the arc, ending at ``segment_length``), after the
    start point; ``travel`` is the rollout's travel at each point. A rollout's point i is
    exactly what :func:`local_arcs` places there, rotated into the arc's start pose.
    """

    ndim: int
    start: tuple[float, float, float]  # x, y, heading
    segment_length: float
    s_local: np.ndarray
    travel: np.ndarray
