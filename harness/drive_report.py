"""The report's closed-loop section: what a user of MPC chooses from.

For each corridor (the world's ``preset``, else its options) and control precision (ndiv),
one curve per searcher against cycles per step:

- **success rate** (drives that reached the end) with its Wilson 95% interval (exact enough
  at the few tens of drives a cell has, and never outside [0, 1] like the normal
  approximation);
- **mean progress**: metres along the centreline where the drive stopped, as a fraction of
  the finish distance (1 = reached);
- the **per-step regret** distribution (best cost found - the step's exact optimum): median
  and interquartile band in the figure, median and 90th percentile in the table, over every
  step of every drive, and the fraction of steps that found their optimum.

Called by :func:`harness.report.build_report` with the drives of the store (trials whose
``result.drive`` is set) and its document and figure helpers.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Z95 = 1.959963984540054
FIGURE_PREFIX = "closed-loop-"


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for ``k`` successes in ``n`` trials (nan, nan for n = 0)."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def corridor_label(config: dict) -> str:
    world = config.get("world") or {}
    opts = world.get("options", {})
    if "preset" in opts:
        return str(opts["preset"])
    return world.get("name", "-") + (
        "[" + ",".join(f"{k}={v}" for k, v in sorted(opts.items())) + "]" if opts else ""
    )


def precision_label(config: dict) -> str:
    space = config.get("space", {})
    ndiv = space.get("ndiv")
    name = {3: "coarse", 5: "fine"}.get(ndiv) if space.get("ndim") == 4 else None
    return f"{name} (ndiv={ndiv})" if name else f"ndim={space.get('ndim')},ndiv={ndiv}"


@dataclass
class DriveGroup:
    """The drives of one suite, corridor, precision, searcher and cycles per step."""

    suite: str
    scenario: str
    corridor: str
    precision: str
    searcher: str
    cycles_per_step: int
    drives: list[dict] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.drives)

    @property
    def reached(self) -> int:
        return sum(bool(d["reached"]) for d in self.drives)

    @property
    def success(self) -> float:
        return self.reached / self.n if self.n else math.nan

    @property
    def wilson(self) -> tuple[float, float]:
        return wilson(self.reached, self.n)

    @property
    def progress(self) -> float:
        """Mean fraction of the finish distance covered (1 = reached)."""
        return float(np.mean([min(1.0, d["progress"] / d["end"]) for d in self.drives]))

    @property
    def progress_m(self) -> float:
        return float(np.mean([d["progress"] for d in self.drives]))

    def regrets(self) -> np.ndarray:
        return np.array(
            [
                s["regret"]
                for d in self.drives
                for s in d["step_records"]
                if s.get("regret") is not None
            ],
            dtype=float,
        )

    def found_rate(self) -> float:
        f = [s["found"] for d in self.drives for s in d["step_records"] if s["found"] is not None]
        return float(np.mean(f)) if f else math.nan

    def wall_ms(self) -> float:
        return 1e3 * float(np.mean([d["wall_s_per_step"] for d in self.drives]))


def drive_groups(trials: list[Any]) -> list[DriveGroup]:
    """Group stored drives (``StoredTrial`` with ``result.drive``), in store order."""
    groups: dict[tuple, DriveGroup] = {}
    for t in trials:
        d = t.result.drive
        if d is None or not t.ok:
            continue
        key = (
            t.result.suite,
            t.result.scenario,
            corridor_label(t.config),
            precision_label(t.config),
            t.searcher_label,
            int(d["closed_loop"]["cycles_per_step"]),
        )
        if key not in groups:
            groups[key] = DriveGroup(*key)
        groups[key].drives.append(d)
    return list(groups.values())


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}g}"


def table_rows(groups: list[DriveGroup]) -> list[list[str]]:
    rows = []
    for g in sorted(
        groups,
        key=lambda g: (g.suite, g.corridor, g.precision, g.scenario, g.searcher, g.cycles_per_step),
    ):
        lo, hi = g.wilson
        r = g.regrets()
        rows.append(
            [
                g.scenario,
                g.corridor,
                g.precision,
                g.searcher,
                str(g.cycles_per_step),
                str(g.n),
                f"{g.reached}/{g.n} = {g.success:.2f} [{lo:.2f}, {hi:.2f}]",
                f"{g.progress:.2f} ({g.progress_m:.2f} m)",
                _fmt(float(np.median(r))) if r.size else "-",
                _fmt(float(np.quantile(r, 0.9))) if r.size else "-",
                _fmt(g.found_rate(), 2),
                _fmt(g.wall_ms(), 2),
            ]
        )
    return rows


HEAD = [
    "scenario",
    "corridor",
    "control",
    "searcher",
    "cycles/step",
    "drives",
    "reached the end [Wilson 95%]",
    "mean progress (of the finish)",
    "median step regret",
    "90% step regret",
    "steps at optimum",
    "search ms/step",
]


def _tradeoff_figure(figs, suite: str, corridor: str, precision: str, gs: list[DriveGroup]):
    fig, (ax_s, ax_p, ax_r) = figs.plt.subplots(1, 3, figsize=(15.0, 4.4), layout="constrained")
    by_searcher: dict[tuple[str, str], list[DriveGroup]] = defaultdict(list)
    for g in gs:
        by_searcher[(g.scenario, g.searcher)].append(g)
    several = len({g.scenario for g in gs}) > 1
    for (scenario, name), sg in by_searcher.items():
        sg = sorted(sg, key=lambda g: g.cycles_per_step)
        x = np.array([g.cycles_per_step for g in sg], dtype=float)
        searcher = f"{name} ({scenario})" if several else name
        c = figs.colour(searcher)
        # variants of one searcher (rrhc, rrhc[warm_start=True]) share a colour: dash them
        ls = "--" if "[" in name else "-"
        s = np.array([g.success for g in sg])
        ci = np.array([g.wilson for g in sg])
        ax_s.errorbar(
            x, s, yerr=np.maximum(0.0, [s - ci[:, 0], ci[:, 1] - s]), color=c, marker="o", ms=4,
            capsize=3, ls=ls,
            label=f"{searcher} (n={sg[0].n})",
        )  # fmt: skip
        ax_p.plot(x, [g.progress for g in sg], color=c, marker="o", ms=4, ls=ls, label=searcher)
        med, lo, hi = [], [], []
        for g in sg:
            r = g.regrets()
            med.append(np.median(r) if r.size else np.nan)
            lo.append(np.quantile(r, 0.25) if r.size else np.nan)
            hi.append(np.quantile(r, 0.75) if r.size else np.nan)
        ax_r.plot(x, med, color=c, marker="o", ms=4, ls=ls, label=searcher)
        ax_r.fill_between(x, lo, hi, color=c, alpha=0.12, lw=0)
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
    fig.suptitle(f"{suite}: closed loop, {corridor} corridor, {precision} control", fontsize=10)
    from harness.figures import slug as _slug

    return figs.save(fig, _slug(FIGURE_PREFIX + "tradeoff", suite, corridor, precision))


def add_section(doc, figs, trials: list[Any]) -> None:
    """Append the closed-loop section (nothing when there are no drives)."""
    groups = drive_groups(trials)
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
    )
    doc.table(HEAD, table_rows(groups))
    panels: dict[tuple[str, str, str], list[DriveGroup]] = defaultdict(list)  # all scenarios
    for g in groups:
        panels[(g.suite, g.corridor, g.precision)].append(g)
    for (suite, corridor, precision), gs in panels.items():
        png = _tradeoff_figure(figs, suite, corridor, precision, gs)
        doc.img(
            png,
            f"Closed loop ({corridor} corridor, {precision} control): success rate, mean "
            f"progress and per-step regret against cycles per step",
        )


def format_drives(results: list[Any]) -> str:
    """The printed table of ``hillbench run`` for drives (``TrialResult`` with ``drive``):
    per scenario, cell and searcher, drives that reached the end and the mean progress."""
    groups: dict[tuple[str, str, str], list[dict]] = defaultdict(list)
    failed: dict[tuple[str, str, str], int] = defaultdict(int)
    for r in results:
        label = r.searcher + (
            "[" + ",".join(f"{k}={v}" for k, v in sorted(r.searcher_options.items())) + "]"
            if r.searcher_options
            else ""
        )
        key = (r.scenario, ",".join(f"{k}={v}" for k, v in r.cell.items()) or "-", label)
        if r.error:
            failed[key] += 1
        else:
            groups[key].append(r.drive)
    lines = [["scenario", "cell", "searcher", "reached the end", "mean progress", "steps"]]
    for key in dict.fromkeys([*groups, *failed]):
        ds = groups.get(key, [])
        k, n = sum(bool(d["reached"]) for d in ds), len(ds)
        more = f" ({failed[key]} failed)" if failed.get(key) else ""
        lines.append(
            [
                *key,
                f"{k}/{n}{more}",
                f"{np.mean([min(1.0, d['progress'] / d['end']) for d in ds]):.2f}" if ds else "-",
                f"{np.mean([d['steps'] for d in ds]):.1f}" if ds else "-",
            ]
        )
    widths = [max(len(str(row[i])) for row in lines) for i in range(len(lines[0]))]
    out = []
    for i, row in enumerate(lines):
        out.append("  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if i == 0:
            out.append("  ".join("-" * w for w in widths))
    out.append("closed-loop drives; mean progress = fraction of the finish distance (1 = reached)")
    return "\n".join(out)
