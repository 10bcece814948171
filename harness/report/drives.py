"""The report's closed-loop section: what a user of MPC chooses from.

Design notes: docs/design-notes.md, `harness.report.drives`.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from harness.report.stats import DriveStats, drive_stats
from harness.report.text import (
    drift_text,
    fmt,
    percent,
    progress_text,
    reached_text,
    regret_text,
)
from harness.specs import cell_label

FIGURE_PREFIX = "closed-loop-"


def has_plant(groups: list[DriveStats]) -> bool:
    """Whether any drive of ``groups`` ran on a plant (``closed_loop.plant``): the table then
    has a drift column and the section a drift figure."""
    return any(g.drifts.size for g in groups)


def table_rows(groups: list[DriveStats]) -> list[list[str]]:
    drift = has_plant(groups)
    rows = []
    for g in sorted(
        groups,
        key=lambda g: (
            g.suite,
            g.corridor,
            g.resolution,
            g.scenario,
            g.searcher,
            g.cycles_per_step,
        ),
    ):
        rows.append(
            [
                g.scenario,
                g.corridor,
                g.resolution,
                g.searcher,
                fmt(g.cycles_per_step),
                reached_text(g, ci=True),
                progress_text(g),
                regret_text(g, 0.5),
                regret_text(g, 0.9),
                percent(g.found_rate),
                fmt(g.wall_ms_per_step),
                *([drift_text(g)] if drift else []),
            ]
        )
    return rows


HEAD = [
    "scenario",
    "corridor",
    "control",
    "searcher",
    "cycles/step",
    "reached the end [Wilson 95%]",
    "mean progress (of the finish)",
    "median step regret",
    "90% step regret",
    "steps at optimum",
    "search ms/step",
]
#: the column added when some drive ran on a plant
DRIFT_HEAD = "plan/plant drift, mm a step: mean (max)"


def table_head(groups: list[DriveStats]) -> list[str]:
    return HEAD + ([DRIFT_HEAD] if has_plant(groups) else [])


#: swept keys a trade-off figure shows on its axis (cycles per step) or its panel (corridor,
#: control resolution); any other swept key gets a curve of its own
_FIGURE_KEYS = ("closed_loop.cycles_per_step", "world.preset", "space.ndiv")


def _curve_cell(g: DriveStats) -> str:
    """The cell's swept keys that are not the figure's own, as a label ("" when none)."""
    rest = {k: v for k, v in g.cell.items() if k not in _FIGURE_KEYS}
    return cell_label(rest) if rest else ""


def tradeoff_curves(gs: list[DriveStats]) -> dict[str, tuple[str, list[DriveStats]]]:
    """The curves of one trade-off panel: label -> (drives per point, its points by budget).

    One curve per searcher and setting: the scenarios of one setting (closed-loop.toml's sweep
    and its exact-optimum reference, say) are points of one curve. A searcher met in several
    settings (another heuristic, say) gets one curve each, labelled with its scenarios.
    """
    by_searcher: dict[tuple[str, str, str], list[DriveStats]] = defaultdict(list)
    for g in gs:
        by_searcher[(g.searcher, _curve_cell(g), g.setting)].append(g)
    settings = defaultdict(set)
    for name, rest, setting in by_searcher:
        settings[(name, rest)].add(setting)
    out = {}
    for (name, rest, _setting), sg in by_searcher.items():
        sg = sorted(sg, key=lambda g: g.cycles_per_step)
        label = name + (f" {rest}" if rest else "")
        if len(settings[(name, rest)]) > 1:
            label += " (" + "+".join(dict.fromkeys(g.scenario for g in sg)) + ")"
        ns = sorted({g.n for g in sg})
        out[label] = (str(ns[0]) if len(ns) == 1 else f"{ns[0]}-{ns[-1]}", sg)
    return out


#: consecutive budgets further apart than this ratio are joined by a dotted line: nothing was
#: measured between them (closed-loop.toml's 1000 cycles a step and its exact optimum, 1.2e6)
GAP_RATIO = 10.0


def _stretches(x: np.ndarray) -> list[slice]:
    """The index ranges of ``x`` (sorted budgets) with no step of more than GAP_RATIO."""
    cuts = [0, *(i + 1 for i in range(len(x) - 1) if x[i + 1] > GAP_RATIO * x[i]), len(x)]
    return [slice(a, b) for a, b in zip(cuts, cuts[1:], strict=False)]


def _line(ax, x, y, c, ls, label=None):
    """A curve drawn solid (or ``ls``) over measured stretches and dotted across the gaps."""
    y = np.asarray(y, dtype=float)
    parts = _stretches(x)
    for k, sl in enumerate(parts):
        ax.plot(x[sl], y[sl], color=c, marker="o", ms=4, ls=ls, label=label if k == 0 else None)
        if k:
            gap = slice(sl.start - 1, sl.start + 1)
            ax.plot(x[gap], y[gap], color=c, ls=":", lw=1, alpha=0.6)
    return parts


def _tradeoff_figure(figs, suite: str, corridor: str, resolution: str, gs: list[DriveStats]):
    fig, (ax_s, ax_p, ax_r) = figs.plt.subplots(1, 3, figsize=(15.0, 4.4), layout="constrained")
    for searcher, (n, sg) in tradeoff_curves(gs).items():
        x = np.array([g.cycles_per_step for g in sg], dtype=float)
        c = figs.colour(searcher)
        # variants of one searcher (rrhc, rrhc[warm_start=True]) share a colour: dash them
        ls = "--" if "[" in sg[0].searcher else "-"
        s = np.array([g.success_rate for g in sg])
        ci = np.array([g.success_ci for g in sg])
        ax_s.errorbar(
            x, s, yerr=np.maximum(0.0, [s - ci[:, 0], ci[:, 1] - s]), color=c, marker="none",
            capsize=3, ls="none",
        )  # fmt: skip
        _line(ax_s, x, s, c, ls, label=f"{searcher} (n={n})")
        _line(ax_p, x, [g.progress for g in sg], c, ls)
        med = [g.regret_quantile(0.5) for g in sg]
        lo = np.array([g.regret_quantile(0.25) for g in sg])
        hi = np.array([g.regret_quantile(0.75) for g in sg])
        for sl in _line(ax_r, x, med, c, ls):
            ax_r.fill_between(x[sl], lo[sl], hi[sl], color=c, alpha=0.12, lw=0)
    for ax in (ax_s, ax_p, ax_r):
        ax.set_xscale("log")
        figs.plain_log_ticks(ax, "x")
        ax.set_xlabel("search cycles per control step")
        ax.grid(True, which="both", alpha=0.3)
    ax_s.set_ylim(-0.03, 1.03)
    ax_p.set_ylim(-0.03, 1.03)
    ax_s.set_ylabel("drives that reached the end")
    ax_s.set_title("success rate, Wilson 95% interval", fontsize=10)
    ax_p.set_ylabel("mean progress / finish distance")
    ax_p.set_title("mean progress along the centreline", fontsize=10)
    ax_r.set_yscale("symlog", linthresh=1e-3)
    ax_r.set_ylim(bottom=0)
    ax_r.set_ylabel("per-step regret (best found - optimum)")
    ax_r.set_title("per-step regret: median, interquartile band", fontsize=10)
    ax_s.legend(fontsize=7)
    fig.suptitle(f"{suite}: closed loop, {corridor} corridor, {resolution} control", fontsize=10)
    from harness.report.figures import slug as _slug

    return figs.save(fig, _slug(FIGURE_PREFIX + "tradeoff", suite, corridor, resolution))


def _drift_figure(figs, suite: str, corridor: str, resolution: str, gs: list[DriveStats]):
    """Plan/plant drift against cycles per step, one curve per searcher and setting: the mean
    over every step (line) and the largest (hollow marker)."""
    fig, ax = figs.plt.subplots(figsize=(6.0, 4.0), layout="constrained")
    for searcher, (n, sg) in tradeoff_curves(gs).items():
        sg = [g for g in sg if g.drifts.size]
        if not sg:
            continue
        x = np.array([g.cycles_per_step for g in sg], dtype=float)
        c = figs.colour(searcher)
        ls = "--" if "[" in sg[0].searcher else "-"
        _line(ax, x, [1e3 * g.drifts.mean() for g in sg], c, ls, label=f"{searcher} (n={n})")
        ax.plot(x, [1e3 * g.drifts.max() for g in sg], color=c, marker="o", mfc="none", ls="none")
    ax.set_xscale("log")
    figs.plain_log_ticks(ax, "x")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("search cycles per control step")
    ax.set_ylabel("plant's distance from the plan's step end, mm")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(
        f"{suite}: plan/plant drift, {corridor} corridor, {resolution} control\n"
        "mean over every step (line), largest (hollow marker)",
        fontsize=9,
    )
    from harness.report.figures import slug as _slug

    return figs.save(fig, _slug(FIGURE_PREFIX + "drift", suite, corridor, resolution))


def add_section(doc, figs, trials: list[Any]) -> None:
    """Append the closed-loop section (nothing when there are no drives)."""
    groups = drive_stats(trials)
    if not groups:
        return
    doc.h(2, "Closed loop: the robot drives the corridor")
    doc.p(
        "Receding-horizon drives (`closed_loop`): at every control step the searcher gets the "
        "cycles per step from the robot's current pose, the robot executes the first "
        "segment(s) of the best plan, and the drive ends at the finish, a collision, or the "
        "step limit. Success: the drive reached the finish (Wilson 95% interval). Progress: "
        "where it stopped along the centreline, as a fraction of the finish distance. Step "
        "regret: best cost found in the step minus the step's exact optimum (the whole "
        "landscape tabulated at that pose); steps at optimum: the fraction with zero regret."
        + (
            " Plan/plant drift (drives with `closed_loop.plant`: planned on one model, driven "
            "on another): how far the plant's robot ended each step from where the planning "
            "model put it, mean over every step and the largest, in mm."
            if has_plant(groups)
            else ""
        )
    )
    doc.table(table_head(groups), table_rows(groups))
    panels: dict[tuple[str, str, str], list[DriveStats]] = defaultdict(list)  # all scenarios
    for g in groups:
        if g.n:  # a cell whose every drive failed has its table row, and no point to draw
            panels[(g.suite, g.corridor, g.resolution)].append(g)
    for (suite, corridor, resolution), gs in panels.items():
        png = _tradeoff_figure(figs, suite, corridor, resolution, gs)
        doc.img(
            png,
            f"Closed loop ({corridor} corridor, {resolution} control): success rate, mean "
            f"progress and per-step regret against cycles per step",
        )
        if has_plant(gs):
            png = _drift_figure(figs, suite, corridor, resolution, gs)
            doc.img(
                png,
                f"Plan/plant drift ({corridor} corridor, {resolution} control) against cycles "
                f"per step",
            )
