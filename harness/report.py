"""The report: tables and figures that stand next to the paper's, from the results store.

``build_report`` writes ``report.md`` (figures linked from ``figures/``) and ``report.html``
(self-contained: every figure embedded as a base64 PNG; the SVGs sit beside it in
``figures/``). It reads each suite's latest run, so an edited scenario's old trials do not mix
into its tables.

Figures, detected from what the cells sweep and how they stop:

- ``fig3-*`` / ``fig4-*`` / ``fig5-*``: mean cycles / n_config against ``space.ndim`` /
  ``space.ndiv`` / ``heuristic.f`` (the paper's Fig. 3, 4, 5), log scale, one panel per target,
  one line per searcher, bootstrap 95% CI as error bars; an open marker is a lower bound
  (some runs hit the budget).
- ``fig7-*`` / ``fig8-*`` (or ``anytime-*``): best-so-far cost against cycles for each searcher
  and control resolution, from cells with ``stop = "budget"`` (the paper's Fig. 7 wide and
  Fig. 8 thin corridors): mean (the paper's curve) and median with the interquartile band.
- ``ecdf-*``: runtime ECDFs per scenario, pooled over its cells and targets.

The paper's quoted real-world numbers (its section 4) are tabled beside the measured ones when
the store holds robot cells that match them (world preset wide/thin, ndim 4, ndiv 3 or 5).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
import os
import re
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness import drive_report
from harness.stats import (
    REFERENCE,
    Speedup,
    TargetStats,
    anytime,
    cycle_grid,
    runtime_ecdf,
    speedups,
    target_stats,
)
from harness.store import ResultsStore, StoredTrial

SWEEP_FIGURES = {
    "space.ndim": ("fig3", "ndim"),
    "space.ndiv": ("fig4", "ndiv"),
    "heuristic.f": ("fig5", "f"),
}
PAPER_SEARCHERS = ("rrhc", "grid-refinement", "random")
FIGURE_PREFIXES = (
    "fig3-", "fig4-", "fig5-", "fig7-", "fig8-", "anytime-", "ecdf-", drive_report.FIGURE_PREFIX,
)  # fmt: skip

#: The paper's section 4 (real-world verification): mean cycles to the global minimum per
#: searcher, and the mean minimum cost, for each corridor and control resolution.
PAPER_REAL_WORLD: dict[tuple[str, str], dict[str, Any]] = {
    ("wide", "coarse"): {
        "cycles": {"rrhc": 468, "grid-refinement": 3219, "random": 2735},
        "min_cost": 0.0410,
    },
    ("wide", "fine"): {
        "cycles": {"rrhc": 1.1e5, "grid-refinement": 5.5e5, "random": 5.0e5},
        "min_cost": 0.0285,
    },
    ("thin", "coarse"): {
        "cycles": {"rrhc": 175, "grid-refinement": 2526, "random": 646},
        "min_cost": 0.8522,
    },
    ("thin", "fine"): {
        "cycles": {"rrhc": 4.6e4, "grid-refinement": 6.0e5, "random": 4.7e5},
        "min_cost": 0.4527,
    },
}
RESOLUTION = {3: "coarse", 5: "fine"}  # ndiv of the paper's coarse and fine control (ndim 4)


@dataclass
class ReportPaths:
    md: Path
    html: Path
    figures: Path
    images: list[Path] = field(default_factory=list)  # PNG
    svgs: list[Path] = field(default_factory=list)


# -- small helpers ---------------------------------------------------------------------------


def _slug(*parts: Any) -> str:
    text = "-".join(str(p) for p in parts if p not in (None, ""))
    return re.sub(r"[^A-Za-z0-9.=_-]+", "_", text).strip("_")[:120] or "x"


def _num(x: float, lower: bool = False) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "censored" if x > 0 else "-inf"
    a = abs(x)
    text = f"{x:.3g}" if (a >= 1e5 or (0 < a < 1e-3)) else f"{x:.4g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return ("≥" if lower else "") + text


def _ci(ci: tuple[float, float]) -> str:
    lo, hi = ci
    if math.isnan(lo) or math.isnan(hi):
        return ""
    return f" [{_num(lo)}, {_num(hi)}]"


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", str(text).lower())


class _Recordings:
    """Finds ``<root>/<suite>/<scenario>/<cell>/<searcher>/trial-<k>.rrd`` whatever the sanitiser.

    Names are compared after dropping everything but letters and digits, so the report need
    not repeat the recorder's exact path-sanitising rule.
    """

    def __init__(self, roots: list[Path]) -> None:
        self.files: dict[tuple[str, str, str, str], list[Path]] = defaultdict(list)
        for root in roots:
            if not root.is_dir():
                continue
            for f in sorted(root.glob("*/*/*/*/*.rrd")):
                rel = f.relative_to(root).parts
                key = tuple(_norm(p) for p in rel[:4])
                self.files[key].append(f)

    def find(self, suite: str, scenario: str, cell: str, searcher: str) -> list[Path]:
        out: list[Path] = []
        for c in {cell, "default" if cell in ("-", "") else cell}:
            out.extend(
                self.files.get((_norm(suite), _norm(scenario), _norm(c), _norm(searcher)), [])
            )
        return sorted(set(out), key=lambda p: (len(p.name), p.name))


def _recording_roots(store: ResultsStore) -> list[Path]:
    roots = {Path("recordings")}
    for run in store.runs():
        if run.get("recordings"):
            roots.add(Path(run["recordings"]))
    return sorted(roots)


# -- figures ---------------------------------------------------------------------------------


class _Figures:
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

    def colour(self, searcher: str):
        if searcher not in self.colours:
            cycle = self.plt.rcParams["axes.prop_cycle"].by_key()["color"]
            fixed = {"rrhc": 0, "grid-refinement": 1, "random": 2}
            base = searcher.split("[")[0]
            idx = fixed.get(
                base, 3 + len([s for s in self.colours if s.split("[")[0] not in fixed])
            )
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
        fig.savefig(png, dpi=110)
        fig.savefig(svg)
        self.plt.close(fig)
        self.png.append(png)
        self.svg.append(svg)
        return png


def _sweep_figure(
    figs: _Figures,
    suite: str,
    scenario: str,
    key: str,
    fixed_label: str,
    rows: list[TargetStats],
    fixed_text: str,
) -> Path | None:
    targets = list(dict.fromkeys(r.target for r in rows))
    searchers = list(dict.fromkeys(r.searcher for r in rows))
    fig_id, short = SWEEP_FIGURES[key]
    fig, axes = figs.plt.subplots(
        1, len(targets), figsize=(5.2 * len(targets), 4.0), squeeze=False, layout="constrained"
    )
    xs = sorted({r.cell[key] for r in rows})
    any_censored = False
    for ax, target in zip(axes[0], targets, strict=True):
        for s in searchers:
            pts = sorted(
                (r.cell[key], r)
                for r in rows
                if r.target == target and r.searcher == s and r.trials
            )
            if not pts:
                continue
            x = np.array([p[0] for p in pts], dtype=float)
            y = np.array([p[1].normalised for p in pts])
            lo = np.array([p[1].normalised_ci[0] for p in pts])
            hi = np.array([p[1].normalised_ci[1] for p in pts])
            lo = np.where(np.isnan(lo), y, lo)
            hi = np.where(np.isnan(hi), y, hi)
            cen = np.array([p[1].censored for p in pts])
            any_censored |= bool(cen.any())
            c = figs.colour(s)
            ax.errorbar(
                x,
                y,
                yerr=[np.maximum(y - lo, 0), np.maximum(hi - y, 0)],
                color=c,
                marker="o",
                capsize=3,
                label=s,
                mfc=c,
            )
            if cen.any():
                ax.plot(x[cen], y[cen], "o", color=c, mfc="white", ms=7, zorder=5)
        ax.set_yscale("log")
        figs.plain_log_ticks(ax, "y")
        ax.set_xticks(xs)
        ax.set_xlabel(short)
        ax.set_ylabel("mean cycles / n_config")
        ax.set_title(f"target {target}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    note = "  (open marker: lower bound, runs censored at the budget)" if any_censored else ""
    fig.suptitle(f"{scenario}: cycles to target against {short} {fixed_text}{note}", fontsize=10)
    return figs.save(fig, _slug(fig_id, short, suite, scenario, fixed_label))


def _ecdf_figure(figs: _Figures, suite: str, scenario: str, rows: list[TargetStats]) -> Path | None:
    searchers = list(dict.fromkeys(r.searcher for r in rows))
    fig, ax = figs.plt.subplots(figsize=(6.0, 4.0), layout="constrained")
    drawn = False
    for s in searchers:
        e = runtime_ecdf([r for r in rows if r.searcher == s])
        if not e.pairs:
            continue
        x = np.concatenate(([e.x[0] if len(e.x) else 1e-9], e.x))
        y = np.concatenate(([0.0], e.y))
        if len(e.x):
            ax.step(
                x,
                y,
                where="post",
                color=figs.colour(s),
                label=f"{s} ({e.pairs} trial-target pairs)",
            )
            drawn = True
    if not drawn:
        figs.plt.close(fig)
        return None
    ax.set_xscale("log")
    figs.plain_log_ticks(ax, "x")
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("cycles / n_config")
    ax.set_ylabel("fraction of (trial, target) pairs solved")
    n_targets = len({r.target for r in rows})
    n_cells = len({r.cell_label for r in rows})
    ax.set_title(
        f"{scenario}: runtime ECDF over {n_cells} cell(s) x {n_targets} target(s)", fontsize=10
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return figs.save(fig, _slug("ecdf", suite, scenario))


def _world_key(config: dict) -> str | None:
    w = config.get("world")
    if not w:
        return None
    return w["name"] + (
        "[" + ",".join(f"{k}={v}" for k, v in sorted(w["options"].items())) + "]"
        if w.get("options")
        else ""
    )


def _preset(t: StoredTrial) -> str | None:
    """``wide`` / ``thin`` for a corridor trial, from the world's options or the names."""
    w = t.config.get("world") or {}
    opts = w.get("options") or {}
    for v in (opts.get("preset"), w.get("name"), t.result.scenario, t.cell_label):
        for p in ("wide", "thin"):
            if isinstance(v, str) and p in v.lower():
                return p
    return None


def _anytime_figure(
    figs: _Figures,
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
    return figs.save(fig, _slug(fig_id, "anytime", suite, title.split(":")[0]))


# -- documents -------------------------------------------------------------------------------


Cell = str | tuple[str, str]  # text, or (text, href)


@dataclass
class _Doc:
    blocks: list[tuple] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", level, text))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, head: list[str], rows: list[list[Cell]]) -> None:
        self.blocks.append(("table", head, rows))

    def img(self, png: Path, caption: str) -> None:
        self.blocks.append(("img", png, caption))

    def ul(self, items: list[str]) -> None:
        self.blocks.append(("ul", items))


def _md_cell(c: Cell) -> str:
    if isinstance(c, tuple):
        return f"[{c[0]}]({c[1]})".replace("|", "\\|")
    return str(c).replace("|", "\\|")


def _render_md(doc: _Doc, out: Path) -> str:
    lines: list[str] = []
    for b in doc.blocks:
        if b[0] == "h":
            lines += ["#" * b[1] + " " + b[2], ""]
        elif b[0] == "p":
            lines += [b[1], ""]
        elif b[0] == "ul":
            lines += [f"- {item}" for item in b[1]] + [""]
        elif b[0] == "table":
            head, rows = b[1], b[2]
            lines.append("| " + " | ".join(head) + " |")
            lines.append("|" + "|".join("---" for _ in head) + "|")
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
            lines.append("")
        elif b[0] == "img":
            rel = os.path.relpath(b[1], out)
            svg = os.path.relpath(b[1].with_suffix(".svg"), out)
            lines += [f"![{b[2]}]({rel})", "", f"*{b[2]}* ([SVG]({svg}))", ""]
    return "\n".join(lines)


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f2f2f2; } td:nth-child(-n+3) { text-align: left; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; }
figcaption { font-size: 0.85em; color: #555; } code { background: #f4f4f4; }
"""


def _inline(text: str) -> str:
    """Markdown's `code` and **bold** in HTML (the only inline marks the report uses)."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


def _html_cell(c: Cell) -> str:
    if isinstance(c, tuple):
        return f'<a href="{html.escape(c[1])}">{html.escape(c[0])}</a>'
    return _inline(str(c))


def _render_html(doc: _Doc, out: Path, title: str) -> str:
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{_CSS}</style></head><body>"
    ]
    for b in doc.blocks:
        if b[0] == "h":
            parts.append(f"<h{b[1]}>{_inline(b[2])}</h{b[1]}>")
        elif b[0] == "p":
            parts.append(f"<p>{_inline(b[1])}</p>")
        elif b[0] == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b[1]) + "</ul>")
        elif b[0] == "table":
            head = "".join(f"<th>{html.escape(h)}</th>" for h in b[1])
            body = "".join(
                "<tr>" + "".join(f"<td>{_html_cell(c)}</td>" for c in row) + "</tr>" for row in b[2]
            )
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif b[0] == "img":
            data = base64.b64encode(b[1].read_bytes()).decode("ascii")
            svg = os.path.relpath(b[1].with_suffix(".svg"), out)
            parts.append(
                f"<figure><img alt='{html.escape(b[2])}' src='data:image/png;base64,{data}'>"
                f"<figcaption>{html.escape(b[2])} (<a href='{html.escape(svg)}'>SVG</a>)"
                f"</figcaption></figure>"
            )
    parts.append("</body></html>")
    return "\n".join(parts)


# -- the report ------------------------------------------------------------------------------


def _stats_table(
    rows: list[TargetStats], ups: dict[tuple, Speedup], recs: _Recordings, out: Path
) -> tuple[list[str], list[list[Cell]]]:
    head = [
        "cell",
        "target",
        "searcher",
        "n_config",
        "K",
        "runs",
        "success",
        "mean cycles [95% CI]",
        "median",
        "mean / n_config",
        "ERT",
        f"speed-up of {REFERENCE} [95% CI]",
        "recordings",
    ]
    body: list[list[Cell]] = []
    cells = list(dict.fromkeys(r.cell_label for r in rows))
    targets = list(dict.fromkeys(r.target for r in rows))
    # searchers side by side for each cell and target: the comparison the table is for
    rows = sorted(rows, key=lambda r: (cells.index(r.cell_label), targets.index(r.target)))
    for r in rows:
        up = ups.get((r.suite, r.scenario, r.cell_label, r.target, r.searcher))
        up_text = "-"
        if up is not None:
            up_text = f"{_num(up.ratio)}x{_ci(up.ci)}" + (" *" if up.rough else "")
        runs = f"{r.trials}" + (f" (+{r.failed} failed)" if r.failed else "")
        links: list[Cell] = []
        files = recs.find(r.suite, r.scenario, r.cell_label, r.searcher)
        link: Cell = "-"
        if files:
            links = [(f.stem, os.path.relpath(f, out)) for f in files[:3]]
            link = (
                links[0]
                if len(files) == 1
                else (f"{len(files)} files", os.path.relpath(files[0].parent, out))
            )
        n_config = f"{r.n_config:.3g}" if r.n_config >= 1e6 else str(r.n_config)
        body.append(
            [
                r.cell_label,
                r.target,
                r.searcher,
                n_config,
                r.K_text,
                runs,
                f"{100 * r.success_rate:.0f}%" if r.trials else "-",
                _num(r.mean, r.censored) + _ci(r.mean_ci),
                _num(r.median),
                _num(r.normalised, r.censored),
                _num(r.ert),
                up_text,
                link,
            ]
        )
    return head, body


def _paper_table(trials: list[StoredTrial], stats: list[TargetStats]) -> list[list[Cell]] | None:
    """Rows: corridor, resolution, searcher, paper cycles, measured cycles, ratios, min cost."""
    meta: dict[tuple, tuple[str, str]] = {}
    for t in trials:
        preset = _preset(t)
        space = t.config.get("space", {})
        res = RESOLUTION.get(space.get("ndiv")) if space.get("ndim") == 4 else None
        if preset and res:
            meta[(t.result.suite, t.result.scenario, t.cell_label)] = (preset, res)
    if not meta:
        return None
    best: dict[tuple[str, str, str], TargetStats] = {}
    for s in stats:
        m = meta.get((s.suite, s.scenario, s.cell_label))
        if m is None or s.target != "global" or s.searcher not in PAPER_SEARCHERS or not s.trials:
            continue
        key = (*m, s.searcher)
        cur = best.get(key)
        # the cell with most runs; between equals the one that stops at the targets
        rank = (s.trials, s.config.get("stop") == "targets")
        if cur is None or rank > (cur.trials, cur.config.get("stop") == "targets"):
            best[key] = s
    rows: list[list[Cell]] = []
    for (preset, res), paper in PAPER_REAL_WORLD.items():
        ref = best.get((preset, res, "rrhc"))
        for searcher in PAPER_SEARCHERS:
            s = best.get((preset, res, searcher))
            p_cycles = paper["cycles"][searcher]
            p_ratio = p_cycles / paper["cycles"]["rrhc"]
            if s is None:
                continue
            m_ratio = s.mean / ref.mean if ref is not None and ref.mean > 0 else float("nan")
            min_cost = float(np.nanmean(s.target_values)) if s.target_values.size else float("nan")
            rows.append(
                [
                    preset,
                    res,
                    searcher,
                    _num(p_cycles),
                    _num(s.mean, s.censored) + _ci(s.mean_ci),
                    f"{100 * s.success_rate:.0f}%",
                    _num(p_ratio) + "x",
                    _num(m_ratio) + "x" if searcher != "rrhc" else "-",
                    _num(paper["min_cost"]),
                    _num(min_cost),
                    f"{s.scenario} {s.cell_label}",
                ]
            )
    return rows or None


def build_report(
    store: ResultsStore,
    out: str | Path,
    suites: list[str] | None = None,
    recordings: list[Path] | None = None,
) -> ReportPaths:
    """Write ``report.md``, ``report.html`` and ``figures/`` under ``out``; return their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figdir = out / "figures"
    if figdir.is_dir():  # a stale figure of ours would mislead; anything else is left alone
        for old in figdir.iterdir():
            if old.suffix in (".png", ".svg") and old.name.startswith(FIGURE_PREFIXES):
                old.unlink()
    figs = _Figures(figdir)
    trials = store.load_latest(suites)
    drives = [t for t in trials if t.result.drive is not None]  # closed loop: their own section
    stats = target_stats([t for t in trials if t.result.drive is None])
    ups = {(u.suite, u.scenario, u.cell_label, u.target, u.searcher): u for u in speedups(stats)}
    recs = _Recordings(recordings or _recording_roots(store))

    doc = _Doc()
    title = "hillbench report"
    doc.h(1, title)
    n_ok = sum(t.ok for t in trials)
    doc.p(
        f"Generated {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')} from `{store.path}`: "
        f"{len(trials)} trials ({n_ok} ok, {len(trials) - n_ok} failed) in "
        f"{len({t.result.suite for t in trials})} suite(s), each suite's latest run."
    )
    doc.p(
        "Cycles are search cycles (one simulate + score of one configuration). A run that never "
        "reached the target is censored: it counts at its budget in the mean, which is then a "
        "lower bound (marked ≥), and the median reads `censored` when the middle run is. "
        "ERT = sum of min(cycles, budget) over runs / successes. Brackets: bootstrap 95% CI "
        "(BCa, seeded). Speed-up of rrhc = mean cycles of the searcher / mean cycles of rrhc, "
        "paired by trial (same world and heuristic instance); * = one side censored. "
        "K = configurations meeting the target (ties)."
    )

    paper_rows = _paper_table(trials, stats)
    by_scenario: dict[tuple[str, str], list[TargetStats]] = defaultdict(list)
    for s in stats:
        by_scenario[(s.suite, s.scenario)].append(s)

    # figures first collected per scenario, then placed in the document
    for (suite, scenario), rows in by_scenario.items():
        doc.h(2, f"{suite} / {scenario}")
        swept = list(dict.fromkeys(k for r in rows for k in r.cell))
        placed = []
        for key in swept:
            if key not in SWEEP_FIGURES or len({r.cell.get(key) for r in rows}) < 2:
                continue
            others = [k for k in swept if k != key]
            combos: dict[str, list[TargetStats]] = defaultdict(list)
            for r in rows:
                combos[",".join(f"{k}={r.cell.get(k)}" for k in others)].append(r)
            for label, crow in combos.items():
                fixed = _fixed_text(crow[0].config, key)
                png = _sweep_figure(
                    figs, suite, scenario, key, label, crow, fixed + (f", {label}" if label else "")
                )
                if png is not None:
                    fig_id, short = SWEEP_FIGURES[key]
                    placed.append(
                        (
                            png,
                            f"{fig_id.replace('fig', 'Fig. ')} analogue: mean cycles / "
                            f"n_config against {short} ({scenario}{', ' + label if label else ''})",
                        )
                    )
        png = _ecdf_figure(figs, suite, scenario, rows)
        if png is not None:
            placed.append((png, f"Runtime ECDF ({scenario})"))
        head, body = _stats_table(rows, ups, recs, out)
        doc.table(head, body)
        for png, caption in placed:
            doc.img(png, caption)

    # anytime curves: stop = "budget" cells, one figure per world (or scenario without one)
    groups: dict[tuple[str, str], dict[tuple[str, str], list[StoredTrial]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for t in trials:
        if not t.ok or t.config.get("stop") != "budget":
            continue
        wk = _world_key(t.config) or t.result.scenario
        world_cfg = t.config.get("world")
        group_key = (t.result.suite, wk if world_cfg else t.result.scenario)
        res = _resolution_label(t)
        groups[group_key][(t.searcher_label, res)].append(t)
    if groups:
        doc.h(2, "Best cost against cycles (stop = budget)")
        doc.p(
            "The paper's Fig. 7 (wide corridor) and Fig. 8 (thin corridor): the best cost found "
            "so far, over trials, for each searcher and control resolution; left the mean, "
            "right the median with the interquartile band."
        )
        for (suite, wk), g in groups.items():
            sample = next(iter(g.values()))[0]
            preset = _preset(sample)
            fig_id = {"wide": "fig7", "thin": "fig8"}.get(preset or "", "anytime")
            scen = sorted({t.result.scenario for ts in g.values() for t in ts})
            title_txt = f"{', '.join(scen)}: best-so-far cost ({wk})"
            png = _anytime_figure(figs, suite, title_txt, fig_id, dict(g))
            if png is not None:
                label = {"fig7": "Fig. 7 analogue", "fig8": "Fig. 8 analogue"}.get(
                    fig_id, "Anytime"
                )
                doc.img(png, f"{label}: {title_txt}")
            rows = []
            for (searcher, res), ts in g.items():
                best = np.array([t.result.best_cost for t in ts])
                rows.append(
                    [
                        searcher,
                        res or "-",
                        str(len(ts)),
                        str(ts[0].result.budget),
                        _num(float(np.mean(best))),
                        _num(float(np.median(best))),
                    ]
                )
            doc.table(
                [
                    "searcher",
                    "resolution",
                    "runs",
                    "budget",
                    "mean final best cost",
                    "median final best cost",
                ],
                rows,
            )

    drive_report.add_section(doc, figs, drives)

    if paper_rows:
        doc.h(2, "The paper's real-world numbers beside the measured ones")
        doc.p(
            "Paper: Davies et al., section 4 (mean cycles to the global minimum over 100 "
            "trials; mean minimum cost). Measured: mean cycles to target `global` with its "
            "bootstrap CI, and the mean of each instance's global minimum (tabulated exactly)."
        )
        doc.table(
            [
                "corridor",
                "control",
                "searcher",
                "paper cycles",
                "measured cycles [95% CI]",
                "success",
                "paper x rrhc",
                "measured x rrhc",
                "paper min cost",
                "measured min cost",
                "cell",
            ],
            paper_rows,
        )

    failed = [t for t in trials if not t.ok]
    if failed:
        doc.h(2, f"Failed trials ({len(failed)})")
        doc.p(
            "A plugin raised in these trials; they are left out of the statistics above and "
            "run again by the next `hillbench run` of the suite."
        )
        doc.table(
            ["scenario", "cell", "searcher", "trial", "error"],
            [
                [
                    t.result.scenario,
                    t.cell_label,
                    t.searcher_label,
                    str(t.result.trial),
                    (t.result.error or "")[:200],
                ]
                for t in failed[:50]
            ],
        )

    if figs.png:
        doc.h(2, "Figures")
        doc.ul([f"`{os.path.relpath(p, out)}` (+ `.svg`)" for p in figs.png])

    md_path = out / "report.md"
    html_path = out / "report.html"
    md_path.write_text(_render_md(doc, out))
    html_path.write_text(_render_html(doc, out, title))
    return ReportPaths(md_path, html_path, figdir, list(figs.png), list(figs.svg))


def _fixed_text(config: dict, key: str) -> str:
    """The settings the sweep holds fixed, as the paper's captions give them."""
    parts = []
    space = config.get("space", {})
    if key != "space.ndim" and "ndim" in space:
        parts.append(f"ndim={space['ndim']}")
    if key != "space.ndiv" and "ndiv" in space:
        parts.append(f"ndiv={space['ndiv']}")
    h = (config.get("heuristic") or {}).get("options", {})
    if key != "heuristic.f" and "f" in h:
        parts.append(f"f={h['f']}")
    return "(" + ", ".join(parts) + ")" if parts else ""


def _resolution_label(t: StoredTrial) -> str:
    space = t.config.get("space", {})
    ndiv = space.get("ndiv")
    name = RESOLUTION.get(ndiv) if space.get("ndim") == 4 and _preset(t) else None
    base = f"ndiv={ndiv}" if ndiv is not None else ""
    return f"{name} ({base})" if name else base
