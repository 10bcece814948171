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


def test_a_censored_cell_is_no_point_of_the_curve():
    """Issue 17 item 4: the line joins measured means only; a cell with censored runs shows
    its ERT (some run reached the target) or an upward arrow from its budget (none did)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.text import Annotation

    from harness.report.figures import _draw_points

    trials = []
    for f, reached in ((2, 4), (3, 2), (4, 0)):  # all reach; half censored; all censored
        cell = bowl_cell(2, 3, f=f, targets=(0.0,), budget=500, cell={"heuristic.f": f})
        for k in range(4):
            cycles = 10 * (k + 1) if k < reached else None
            hit = {"0": TargetResult("0", 0.0, 1e-9, cycles, 1)}
            trials.append(result(TrialSpec(cell, Component("rrhc"), k, 0), targets=hit))
    rows = sorted(target_stats(trials), key=lambda r: r.cell["heuristic.f"])
    assert [r.censored for r in rows] == [False, True, True]
    fig, ax = plt.subplots()
    x = np.array([2.0, 3.0, 4.0])
    kinds = _draw_points(ax, "C0", x, rows)
    assert kinds == {"mean", "ert", "bound"}
    line = ax.get_lines()[0]
    ys = np.asarray(line.get_ydata(), dtype=float)
    assert ys[0] == rows[0].normalised and np.isnan(ys[1:]).all()  # censored cells: no point
    arrows = [a for a in ax.get_children() if isinstance(a, Annotation)]
    tails = {round(float(a.xyann[0]), 6) for a in arrows}
    assert 4.0 in tails  # the cell none reached: an arrow up from its budget
    plt.close(fig)
