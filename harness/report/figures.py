"""The report's figures (matplotlib, Agg): the paper's Fig. 3-5 and 7-8 analogues and ECDFs.

Design notes: docs/design-notes.md, `harness.report.figures`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from harness.report.stats import TargetStats, anytime, cycle_grid, per_config, runtime_ecdf
from harness.specs import path_stem
from harness.store.database import StoredTrial

SWEEP_FIGURES = {
    "space.ndim": ("fig3", "ndim"),
    "space.ndiv": ("fig4", "ndiv"),
    "heuristic.f": ("fig5", "f"),
}
FIGURE_PREFIXES = ("fig3-", "fig4-", "fig5-", "fig7-", "fig8-", "anytime-", "ecdf-")
FLOAT_SAFE = 10**300  # beyond this n_config, cycles / n_config is not a plottable float
#: a scenario with more cells than this gets one ECDF panel per target, pooled over its cells
#: (cycles / n_config), not one per cell: a report of hundreds of cells stays readable and quick
ECDF_CELLS = 12
PNG_DPI = 110


def slug(*parts: Any) -> str:
    text = "-".join(str(p) for p in parts if p not in (None, ""))
    return path_stem(text or "x", 120)  # distinct names never share a figure file


class Figures:
    def __init__(self, out: Path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt = plt
        # plain tick labels (log axes default to mathtext, which costs a second a figure) and
        # SVG text kept as text: a report of many figures stays quick to write
        plt.rcParams["svg.fonttype"] = "none"
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        self.png: list[Path] = []
        self.svg: list[Path] = []
        self.colours: dict[str, Any] = {}
        #: figures drawn and saved, cleared for the next of their shape (see :meth:`subplots`)
        self._spare: dict[tuple, tuple[Any, np.ndarray]] = {}
        self._shape: dict[int, tuple] = {}

    def subplots(self, kind: str, nrows: int, ncols: int, figsize: tuple[float, float]):
        """(figure, 2-D array of axes) under constrained layout: a saved figure of this kind
        and shape, cleared, when there is one. Creating the tick objects of new axes is a
        good part of drawing a figure; a report of many figures of one shape reuses them."""
        key = (kind, nrows, ncols, figsize)
        spare = self._spare.pop(key, None)
        if spare is not None:
            fig, axes = spare
            fig.set_layout_engine("constrained")
        else:
            fig, axes = self.plt.subplots(
                nrows, ncols, figsize=figsize, squeeze=False, layout="constrained"
            )
        self._shape[id(fig)] = (key, axes)
        return fig, axes

    def discard(self, fig) -> None:
        """Done with ``fig``: kept for the next figure of its shape, or closed."""
        shape = self._shape.pop(id(fig), None)
        if shape is None:
            self.plt.close(fig)
            return
        key, axes = shape
        _clear(fig, axes)
        old = self._spare.pop(key, None)
        if old is not None:
            self.plt.close(old[0])
        self._spare[key] = (fig, axes)

    def close(self) -> None:
        """Close the spare figures (the report is drawn)."""
        for fig, _ in self._spare.values():
            self.plt.close(fig)
        self._spare.clear()

    def colour(self, searcher: str):
        """The paper's three searchers keep their colours; every other name (a variant such as
        ``rrhc[memory=True]`` included) takes the next free one, so no two lines share one."""
        if searcher not in self.colours:
            cycle = self.plt.rcParams["axes.prop_cycle"].by_key()["color"]
            fixed = {"rrhc": 0, "grid-refinement": 1, "random": 2}
            idx = fixed.get(searcher, 3 + len([s for s in self.colours if s not in fixed]))
            self.colours[searcher] = cycle[idx % len(cycle)]
        return self.colours[searcher]

    @staticmethod
    def plain_log_ticks(ax, axis: str = "y") -> None:
        from matplotlib.ticker import FuncFormatter, NullFormatter

        target = ax.yaxis if axis == "y" else ax.xaxis
        target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        lo, hi = ax.get_ylim() if axis == "y" else ax.get_xlim()
        if lo > 0 and hi / lo < 30:  # under ~1.5 decades: label the 2s and 5s as well

            def minor(v, _):
                return f"{v:g}" if f"{v:.0e}"[0] in "25" else ""

            target.set_minor_formatter(FuncFormatter(minor))
        else:
            target.set_minor_formatter(NullFormatter())

    def save(self, fig, name: str) -> Path:
        png = self.out / f"{name}.png"
        svg = self.out / f"{name}.svg"
        # laid out once, at the PNG's dpi, then rendered twice: ``savefig`` with a layout
        # engine draws the whole figure once more per format only to lay it out again
        engine = fig.get_layout_engine()
        if engine is not None:
            fig.set_dpi(PNG_DPI)
            engine.execute(fig)
            fig.set_layout_engine(None)  # "none" keeps a placeholder, and savefig the draw
        fig.savefig(png, dpi=PNG_DPI)
        fig.savefig(svg)
        self.discard(fig)
        self.png.append(png)
        self.svg.append(svg)
        return png


def _clear(fig, axes: np.ndarray) -> None:
    """``fig`` as :meth:`Figures.subplots` made it, but for the tick objects of its axes:
    no data, legend, title or label; linear scales, limits from the next data, every axes
    visible where its subplot spec puts it."""
    from matplotlib.transforms import Bbox

    for legend in list(fig.legends):
        legend.remove()
    for ax in axes.flat:
        if ax.legend_ is not None:
            ax.legend_.remove()
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts, *ax.images]:
            artist.remove()
        ax.containers.clear()
        ax.dataLim = Bbox.null()
        ax.ignore_existing_data_limits = True
        ax.set_xscale("linear")
        ax.set_yscale("linear")
        ax.set_autoscale_on(True)
        ax.set_title("")
        ax.set_xlabel("")
        ax.set_ylabel("")
        ax.set_visible(True)
        ax.set_position(ax.get_subplotspec().get_position(fig))
        ax.set_in_layout(True)  # set_position takes it out of the layout


def panels(rows: list[TargetStats]) -> list[tuple[str, ...]]:
    """The targets drawn together: those whose rows are the same in every cell of ``rows``."""
    covers: dict[str, frozenset[int]] = {}
    for t in dict.fromkeys(t for r in rows for t in r.targets):
        covers[t] = frozenset(id(r) for r in rows if t in r.targets)
    out: list[list[str]] = []
    for t, ids in covers.items():
        for group in out:
            if covers[group[0]] == ids:
                group.append(t)
                break
        else:
            out.append([t])
    return [tuple(g) for g in out]


def _dodge(m: int, i: int, width: float = 0.24) -> float:
    """Sideways offset of the i-th of m searchers, in units of the category spacing."""
    return 0.0 if m < 2 else (i - (m - 1) / 2) * width / (m - 1)


def sweep_figure(
    figs: Figures,
    suite: str,
    scenario: str,
    key: str,
    fixed_label: str,
    rows: list[TargetStats],
    fixed_text: str,
) -> Path | None:
    groups = panels(rows)
    searchers = list(dict.fromkeys(r.searcher for r in rows))
    fig_id, short = SWEEP_FIGURES[key]
    xs = sorted({r.cell[key] for r in rows})
    fig, axes = figs.subplots("sweep", 1, len(groups), (5.4 * len(groups), 4.6))
    drawn = False
    marks: set[str] = set()
    for ax, group in zip(axes[0], groups, strict=True):
        for i, s in enumerate(searchers):
            pts = sorted(
                ((r.cell[key], r) for r in rows if group[0] in r.targets and r.searcher == s),
                key=lambda p: p[0],
            )
            # a mean / n_config that a float cannot hold is left out (no point to draw)
            pts = [(v, r) for v, r in pts if r.trials and r.n_config < FLOAT_SAFE]
            pts = [(v, r) for v, r in pts if r.normalised > 0]
            c = figs.colour(s)
            # a legend entry even with nothing to draw: a searcher never vanishes silently
            ax.plot([], [], color=c, marker="o", label=s)
            if not pts:
                continue
            drawn = True
            x = np.array([xs.index(v) for v, _ in pts], dtype=float) + _dodge(len(searchers), i)
            marks |= _draw_points(ax, c, x, [r for _, r in pts])
    _mark_legend(axes[0][0], marks)
    for ax, group in zip(axes[0], groups, strict=True):
        ax.set_yscale("log")
        figs.plain_log_ticks(ax, "y")
        ax.set_xticks(range(len(xs)), [str(v) for v in xs])
        ax.set_xlim(-0.5, len(xs) - 0.5)
        ax.set_xlabel(short)
        ax.set_ylabel("mean cycles / n_config")
        ax.set_title("target " + " = ".join(group) if len(group) > 1 else f"target {group[0]}")
        ax.grid(True, which="both", alpha=0.3)
    if not drawn:
        figs.discard(fig)
        return None
    handles, labels = axes[0][0].get_legend_handles_labels()
    ncols = len(labels) if len(labels) <= 3 * len(groups) else 2 * len(groups)
    fig.legend(handles, labels, loc="outside lower center", ncols=ncols, fontsize=8)
    fig.suptitle(f"{scenario}: cycles to target against {short} {fixed_text}", fontsize=10)
    return figs.save(fig, slug(fig_id, short, suite, scenario, fixed_label))


def _draw_points(ax, c, x: np.ndarray, rows: list[TargetStats]) -> set[str]:
    """One searcher's points of a sweep panel; returns the kinds of mark it drew.

    A mean (no run censored) is a point with its bootstrap interval, a diamond when its run
    lengths were computed (exact); the line joins these only. A cell with censored runs is
    no point of the curve: its ERT with its interval as an open square when some run
    succeeded, else an upward arrow from the budget (the mean is at least there). Marks of
    one kind are drawn in one call (a panel of 25 cells is then a few artists, not 100).
    """
    y = np.array([r.normalised for r in rows])
    cen = np.array([r.censored for r in rows])
    ax.plot(x, np.where(cen, np.nan, y), color=c, lw=1.6)  # through measured means only
    kinds: set[str] = set()
    means: dict[bool, list[tuple[float, float, float, float]]] = {False: [], True: []}
    erts: dict[bool, list[tuple[float, float, float, float]]] = {False: [], True: []}
    grey_dashes: list[tuple[float, float]] = []  # the budget under an ERT
    own_dashes: list[tuple[float, float]] = []  # the budget of a cell none reached
    open_diamonds: list[tuple[float, float]] = []
    for xi, yi, r in zip(x, y, rows, strict=True):
        exact = r.run_length != "simulated"
        if exact and r.censored:
            kinds.add("exact-censored")
        if not r.censored:
            lo, hi = (v if not math.isnan(v) else yi for v in r.normalised_ci)
            kinds.add("exact" if exact else "mean")
            means[exact].append((xi, yi, max(yi - lo, 0), max(hi - yi, 0)))
        elif r.successes:
            e = per_config(r.ert, r.n_config)
            lo, hi = (per_config(v, r.n_config) for v in r.ert_ci)
            open_above = not math.isfinite(hi) and not math.isnan(hi)  # too few successes
            lo, hi = (e if math.isnan(lo) else lo), (e if not math.isfinite(hi) else hi)
            kinds.add("ert")
            if open_above:  # the interval has no upper end: an arrow says so
                _arrow(ax, xi, e, c)
            grey_dashes.append((xi, per_config(r.budget, r.n_config)))
            erts[exact].append((xi, e, max(e - lo, 0), max(hi - e, 0)))
        else:
            b = per_config(r.budget, r.n_config)
            kinds.add("bound")
            own_dashes.append((xi, b))
            _arrow(ax, xi, b, c)
            if exact:
                open_diamonds.append((xi, b))
    for exact, pts in means.items():
        if pts:
            px, py, down, up = np.array(pts).T
            marker, ms = ("D", 6) if exact else ("o", 5)
            ax.errorbar(px, py, yerr=[down, up], color=c, marker=marker, ms=ms, ls="none",
                        capsize=3)  # fmt: skip
    _budget_dashes(ax, grey_dashes)
    _budget_dashes(ax, own_dashes, c)
    for exact, pts in erts.items():
        if pts:
            px, py, down, up = np.array(pts).T
            ax.errorbar(px, py, yerr=[down, up], color=c, marker="D" if exact else "s",
                        mfc="white", mew=1.5, ms=7, ls="none", capsize=3, zorder=5)  # fmt: skip
    if open_diamonds:
        px, py = np.array(open_diamonds).T
        ax.plot(px, py, "D", color=c, mfc="white", mew=1.5, ms=6, zorder=6)
    return kinds


def _budget_dashes(ax, points: list[tuple[float, float]], c="0.45") -> None:
    """The budget of censored points, narrower than the sideways offset of searchers."""
    if points:
        px, py = np.array(points).T
        ax.plot(px, py, "_", color=c, ms=8, mew=2, zorder=4)


def _arrow(ax, x: float, y: float, c) -> None:
    """An upward arrow from ``y``: a value (or an interval) with no known upper end."""
    ax.annotate(
        "",
        xy=(x, y * 4),
        xytext=(x, y),
        arrowprops={"arrowstyle": "-|>", "color": c, "lw": 1.5},
        zorder=5,
    )


#: legend entries for the kinds of mark a sweep panel may hold, in this order
_MARKS = {
    "mean": ("o", "0.3", "mean [95% CI]"),
    "exact": ("D", "0.3", "mean, exact run lengths"),
    "ert": ("s", "white", "ERT [95% CI], runs censored (arrow: CI open above)"),
    "bound": ("$\\uparrow$", "0.3", "\u2265 budget (dash), none reached"),
    "exact-censored": ("D", "white", "open diamond: exact run lengths, censored"),
}


def _mark_legend(ax, kinds: set[str]) -> None:
    if kinds <= {"mean"}:
        return
    for kind, (marker, mfc, label) in _MARKS.items():
        if kind in kinds:
            ax.plot([], [], ls="none", marker=marker, color="0.3", mfc=mfc, label=label)


def ecdf_pooled(cells: int) -> bool:
    """Whether a scenario of ``cells`` cells draws one ECDF panel per target, pooled over its
    cells (as COCO does), not one per cell and target."""
    return cells > ECDF_CELLS


def ecdf_panels(cells: int, targets: int) -> int:
    """How many ECDF panels a scenario of ``cells`` cells and ``targets`` targets draws, at most
    (coincident targets share one)."""
    return targets if ecdf_pooled(cells) else cells * targets


def ecdf_figure(figs: Figures, suite: str, scenario: str, rows: list[TargetStats]) -> Path | None:
    """One panel per cell and target (coincident targets share one), a line per searcher; past
    :data:`ECDF_CELLS` cells, one panel per target over every cell of the scenario."""
    cells = list(dict.fromkeys(r.cell_label for r in rows))
    searchers = list(dict.fromkeys(r.searcher for r in rows))
    boxes = []
    if ecdf_pooled(len(cells)):
        for group in dict.fromkeys(r.targets for r in rows):
            members = [r for r in rows if r.targets == group]
            if any(r.trials for r in members):  # every trial failed: no panel to draw
                boxes.append((f"all {len(cells)} cells", group, members))
    else:
        for cell in cells:
            crow = [r for r in rows if r.cell_label == cell]
            for group in dict.fromkeys(r.targets for r in crow):
                brows = [r for r in crow if r.targets == group]
                if any(r.trials for r in brows):  # every trial failed: no panel to draw
                    boxes.append((cell, group, brows))
    if not boxes:
        return None
    ncols = min(3, len(boxes))
    nrows = math.ceil(len(boxes) / ncols)
    fig, axes = figs.subplots("ecdf", nrows, ncols, (4.6 * ncols, 3.6 * nrows + 0.4))
    for ax in axes.flat[len(boxes) :]:
        ax.set_visible(False)
    for ax, (cell, group, brows) in zip(axes.flat, boxes, strict=False):
        _ecdf_panel(figs, ax, cell, group, brows, searchers)
    fig.suptitle(f"{scenario}: trials that reached the target within x cycles", fontsize=10)
    return figs.save(fig, slug("ecdf", suite, scenario))


def _ecdf_panel(figs: Figures, ax, cell: str, group, brows: list[TargetStats], searchers) -> None:
    """One ECDF panel: a step line per searcher, the budget dashed."""
    normalise = all(r.n_config < FLOAT_SAFE for r in brows)
    budget_x = max(per_config(r.budget, r.n_config) if normalise else r.budget for r in brows)
    lo_x = budget_x
    for s in searchers:
        mine = [b for b in brows if b.searcher == s and b.trials]
        if not mine:
            continue
        e = runtime_ecdf(mine, normalise=normalise)
        c = figs.colour(s)
        reached, trials = sum(b.successes for b in mine), sum(b.trials for b in mine)
        label = f"{s}: {reached}/{trials} reached"
        if len(e.x):
            x = np.concatenate(([e.x[0]], e.x, [budget_x]))
            y = np.concatenate(([0.0], e.y, [e.y[-1]]))
            ax.step(x, y, where="post", color=c, label=label)
            lo_x = min(lo_x, float(e.x[0]))
        else:
            ax.plot([], [], color=c, label=label)
    ax.axvline(budget_x, color="0.45", ls="--", lw=1, label="budget")
    ax.set_xscale("log")
    ax.set_xlim(lo_x / 2, budget_x * 1.6)
    figs.plain_log_ticks(ax, "x")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("cycles / n_config" if normalise else "cycles")
    ax.set_ylabel("fraction of trials")
    ax.set_title(f"{cell}, target {' = '.join(group)}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def anytime_figure(
    figs: Figures,
    suite: str,
    title: str,
    fig_id: str,
    groups: dict[tuple[str, str], list[StoredTrial]],
) -> Path | None:
    budget = max(t.result.budget for ts in groups.values() for t in ts)
    grid = cycle_grid(budget)
    fig, (ax_mean, ax_med) = figs.plt.subplots(1, 2, figsize=(12.0, 4.4), layout="constrained")
    styles = ["-", "--", ":", "-."]
    resolutions = list(dict.fromkeys(res for _, res in groups))
    lows, highs = [], []
    for (searcher, res), ts in groups.items():
        curve = anytime([t.result.trace for t in ts], grid)
        c = figs.colour(searcher)
        ls = styles[resolutions.index(res) % len(styles)]
        label = f"{searcher} {res}".strip()
        ax_mean.plot(grid, curve.mean, color=c, ls=ls, label=f"{label} (n={curve.trials})")
        ax_med.plot(grid, curve.median, color=c, ls=ls, label=label)
        ax_med.fill_between(grid, curve.q25, curve.q75, color=c, alpha=0.12, lw=0)
        finite = curve.mean[np.isfinite(curve.mean)]
        if finite.size:
            lows.append(np.nanmin(np.concatenate([finite, curve.q25[np.isfinite(curve.q25)]])))
            highs.append(np.nanmax(finite))
    lo, hi = (min(lows), max(highs)) if lows else (0, 1)
    for ax in (ax_mean, ax_med):
        ax.set_xscale("log")
        figs.plain_log_ticks(ax, "x")
        if lo > 0 and hi / lo > 50:
            ax.set_yscale("log")
            figs.plain_log_ticks(ax, "y")
        ax.set_xlabel("search cycles")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax_mean.set_ylabel("mean best-so-far cost")
    ax_mean.set_title("mean (the paper's curve)", fontsize=10)
    ax_med.set_ylabel("median best-so-far cost")
    ax_med.set_title("median, interquartile band", fontsize=10)
    fig.suptitle(title, fontsize=10)
    return figs.save(fig, slug(fig_id, "anytime", suite, title.split(":")[0]))
