"""Figures drawn into a reused figure (``Figures.subplots``) are the figures a new one gives."""

from __future__ import annotations

import io

import numpy as np
from helpers import bowl_cell, result

from harness.report.figures import Figures, ecdf_figure, sweep_figure
from harness.report.stats import target_stats
from harness.results import TargetResult
from harness.specs import Component, TrialSpec


def _rows(seed: int, fs: list[int], censor: float = 0.0):
    """Statistics rows of an f sweep: 2 searchers x len(fs) cells x 4 trials, 2 targets."""
    rng = np.random.default_rng(seed)
    trials = []
    for f in fs:
        cell = bowl_cell(2, 3, f=f, targets=(0.0, 0.05), budget=500, cell={"heuristic.f": f})
        for name in ("rrhc", "random"):
            for k in range(4):
                spec = TrialSpec(cell, Component(name), k, 0)
                hits = {}
                for label in ("0", "0.05"):
                    cycles = None if rng.random() < censor else int(rng.integers(1, 400))
                    hits[label] = TargetResult(label, 0.0, 1e-9, cycles, 1)
                trials.append(result(spec, targets=hits))
    return target_stats(trials)


def _png(figs: Figures, draw) -> bytes:
    """The pixels of the PNG ``draw`` saves (the file's bytes hold no date)."""
    from PIL import Image

    png = draw(figs)
    with Image.open(io.BytesIO(png.read_bytes())) as im:
        return np.asarray(im.convert("RGBA")).tobytes()


def test_a_reused_figure_draws_what_a_new_one_draws(tmp_path):
    wide = _rows(1, [2, 3, 4, 5, 6])  # a wider y range, more ticks
    censored = _rows(2, [2, 3, 4], censor=0.3)  # ERT squares, arrows, budget dashes
    cases = [
        # (drawn first, then drawn into the first one's figure): the same shape, other data
        (lambda figs: sweep_figure(figs, "t", "s", "heuristic.f", "", wide, "(x)"),
         lambda figs: sweep_figure(figs, "t", "s", "heuristic.f", "", censored, "(x)")),
        (lambda figs: ecdf_figure(figs, "t", "s", _rows(3, [2, 3, 4])),
         lambda figs: ecdf_figure(figs, "t", "s", censored)),
    ]  # fmt: skip
    for draw_first, draw_second in cases:
        fresh = _png(Figures(tmp_path / "fresh"), draw_second)
        figs = Figures(tmp_path / "reused")
        _png(figs, draw_first)
        ((kept, _),) = figs._spare.values()  # kept for the next figure of its shape
        reused = _png(figs, draw_second)
        assert next(iter(figs._spare.values()))[0] is kept  # it was drawn into
        assert reused == fresh
        figs.close()
        assert not figs._spare
