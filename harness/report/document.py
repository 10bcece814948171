"""The report: a document that explains itself, from the results store.

``build_report`` writes ``report.md`` (figures linked from ``figures/``) and ``report.html``
(self-contained: every figure embedded as a base64 PNG; the SVGs sit beside it in
``figures/``). It reads each suite's latest run, so an edited scenario's old trials do not mix
into its tables.

Design notes: docs/design-notes.md, `harness.report.document`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import os
import re
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.paths import RECORDINGS_DIR
from harness.report import drives as drive_report
from harness.report.figures import (
    FIGURE_PREFIXES,
    SWEEP_FIGURES,
    Figures,
    anytime_figure,
    ecdf_figure,
    ecdf_pooled,
    sweep_figure,
)
from harness.report.stats import REFERENCE, Speedup, TargetStats, is_drive
from harness.report.text import (
    K_text,
    coincidence_notes,
    ert_text,
    fmt,
    mean_text,
    median_text,
    per_config_text,
    searcher_text,
    speedup_of,
    speedup_text,
    success_text,
    table_rows,
    target_text,
)
from harness.specs import corridor_preset, resolution_label, resolution_name, world_label
from harness.store.database import ResultsStore, StoredTrial
from harness.usertext import md_escape

PAPER_SEARCHERS = ("rrhc", "grid-refinement", "random")
#: a sweep is drawn for at most this many settings of the other swept keys (spread over their
#: range; the table has every cell): a scenario of hundreds of cells gets a few figures, not 100
SWEEP_FIGURES_EACH = 6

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

#: The paper's section 3 claims, per swept key: (text, does it hold at this value?).
PAPER_CLAIMS: dict[str, Callable[[Any], str]] = {
    "space.ndim": lambda v: (
        "comparable (ndim ≤ 2)" if v <= 2 else "rrhc significantly faster, up to 1000x"
    ),
    "space.ndiv": lambda v: (
        "comparable (ndiv ≤ 5)" if v <= 5 else "rrhc significantly faster, up to 1000x"
    ),
    "heuristic.f": lambda v: "rrhc faster, by less as f grows",
}


@dataclass
class ReportPaths:
    md: Path
    html: Path
    figures: Path
    images: list[Path] = field(default_factory=list)  # PNG
    svgs: list[Path] = field(default_factory=list)
    #: ``""`` when the report already there was kept (nothing it shows changed), else why it
    #: was drawn: ``"new"`` (no stamp of an earlier one) or the parts of its key that changed
    redrawn: str = "new"


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", str(text).lower())


def _cell_key(label: str) -> str:
    """A cell label whatever the order of its swept keys (the store keeps them sorted)."""
    return ",".join(sorted(_norm(part) for part in str(label).split(",")))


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
                key = (_norm(rel[0]), _norm(rel[1]), _cell_key(rel[2]), _norm(rel[3]))
                self.files[key].append(f)

    def find(self, suite: str, scenario: str, cell: str, searcher: str) -> list[Path]:
        out: list[Path] = []
        out.extend(
            self.files.get((_norm(suite), _norm(scenario), _cell_key(cell), _norm(searcher)), [])
        )
        return sorted(set(out), key=lambda p: (len(p.name), p.name))


def _recording_roots(store: ResultsStore) -> list[Path]:
    roots = {RECORDINGS_DIR}
    for run in store.runs():
        if run.get("recordings"):
            roots.add(Path(run["recordings"]))
    return sorted(roots)


Cell = str | tuple[str, str]  # text, or (text, href)


@dataclass
class Doc:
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
        return f"[{md_escape(c[0])}]({c[1]})".replace("|", "\\|")
    return md_escape(str(c)).replace("|", "\\|")


def _render_md(doc: Doc, out: Path) -> str:
    """Markdown; every text is :func:`~harness.usertext.md_escape`d: a name from a scenario
    file (``<script>``, a newline and ``# heading``, a link) reads as the text it is."""
    md = md_escape
    lines: list[str] = []
    for b in doc.blocks:
        if b[0] == "h":
            lines += ["#" * b[1] + " " + md(b[2]), ""]
        elif b[0] == "p":
            lines += [md(b[1]), ""]
        elif b[0] == "ul":
            lines += [f"- {md(item)}" for item in b[1]] + [""]
        elif b[0] == "table":
            head, rows = b[1], b[2]
            lines.append("| " + " | ".join(_md_cell(h) for h in head) + " |")
            lines.append("|" + "|".join("---" for _ in head) + "|")
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
            lines.append("")
        elif b[0] == "img":
            rel = os.path.relpath(b[1], out)
            svg = os.path.relpath(b[1].with_suffix(".svg"), out)
            cap = md(b[2]).replace("[", "\\[").replace("]", "\\]")
            lines += [f"![{cap}]({rel})", "", f"*{cap}* ([SVG]({svg}))", ""]
    return "\n".join(lines)


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1400px; color: #222;
       padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.8em; }
th, td { border: 1px solid #ccc; padding: 3px 6px; text-align: right; white-space: nowrap; }
th { background: #f2f2f2; vertical-align: bottom; }
th:nth-child(-n+3), td.txt { text-align: left; }
td.txt { white-space: normal; }
td .ci { color: #666; font-size: 0.9em; }
.wide { overflow-x: auto; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; }
figcaption { font-size: 0.85em; color: #555; } code { background: #f4f4f4; }
"""


def _inline(text: str) -> str:
    """Markdown's `code` and **bold** in HTML (the only inline marks the report uses)."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


def _html_td(c: Cell) -> str:
    """Words read from the left (class ``txt``), numbers from the right."""
    words = isinstance(c, tuple) or re.match(r"[A-Za-z]", str(c))
    return f"<td class='txt'>{_html_cell(c)}</td>" if words else f"<td>{_html_cell(c)}</td>"


def _html_cell(c: Cell) -> str:
    """A table cell; an interval or a budget goes on a line of its own, so columns stay narrow."""
    if isinstance(c, tuple):
        return f'<a href="{html.escape(c[1])}">{html.escape(c[0])}</a>'
    text = re.sub(r",(?=\S)", ",<wbr>", _inline(str(c)))  # a cell label breaks between keys
    text = re.sub(
        r" (\[[^\]]*\]|\((?:budget|none)[^)]*\))", r"<br><span class='ci'>\1</span>", text
    )
    return text


def _render_html(doc: Doc, out: Path, title: str) -> str:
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
            body = "".join("<tr>" + "".join(_html_td(c) for c in row) + "</tr>" for row in b[2])
            parts.append(
                f"<div class='wide'><table><thead><tr>{head}</tr></thead>"
                f"<tbody>{body}</tbody></table></div>"
            )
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


# -- what every section reads ----------------------------------------------------------------


@dataclass
class ReportContext:
    """Everything a section may read: the trials, their statistics, figures and recordings."""

    store: ResultsStore
    out: Path
    trials: list[StoredTrial]
    rows: list[TargetStats]  # coincident targets collapsed; closed-loop drives left out
    ups: dict[tuple, Speedup]
    figs: Figures
    recs: _Recordings
    drives: list[StoredTrial] = field(default_factory=list)  # closed-loop drives
    notes: list[str] = field(default_factory=list)  # sections add; the notes section lists

    def speedup(self, s: TargetStats) -> Speedup | None:
        return speedup_of(self.ups, s)

    def by_suite(self) -> dict[str, dict[str, list[TargetStats]]]:
        out: dict[str, dict[str, list[TargetStats]]] = defaultdict(lambda: defaultdict(list))
        for s in self.rows:
            out[s.suite][s.scenario].append(s)
        return out


Section = Callable[[ReportContext, Doc], None]


# -- sections ---------------------------------------------------------------------------------


def _older_note(store, shown: int) -> str:
    """Trials stored but not shown (older runs, other suites): said, so none looks lost."""
    stored = sum(store.count().values())
    if stored <= shown:
        return ""
    return (
        f" (the store holds {stored} trials in all: older runs and other suites are not shown "
        f"here; `hillbench export --all` lists every one)"
    )


def intro_section(ctx: ReportContext, doc: Doc) -> None:
    n_ok = sum(t.ok for t in ctx.trials)
    suites = list(dict.fromkeys(t.result.suite for t in ctx.trials))
    doc.p(
        f"Generated {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')} from "
        f"`{ctx.store.path}`: {len(ctx.trials)} trials ({n_ok} ok, {len(ctx.trials) - n_ok} "
        f"failed) of {len(suites)} suite(s) ({', '.join(suites)}), each suite's latest run"
        + _older_note(ctx.store, len(ctx.trials))
        + "."
    )
    doc.p(
        "How to read it: a **cycle** is one simulate + score of one configuration. A trial that "
        "never reached a target is **censored** at its budget: its mean is then a lower bound "
        "(`≥`, with the budget beside it, and no interval), so the censoring-aware figures "
        "carry the comparison: **ERT** (cycles spent over all runs per success, with its 95% "
        "bootstrap interval) and the **success** rate (with its 95% Wilson interval). Brackets "
        f"are 95% intervals. **{REFERENCE} speed-up** = a searcher's cycles / {REFERENCE}'s on the "
        "same cell, target and trials (means when no run is censored, else ERTs, marked ERT). "
        "**K** = configurations meeting the target. The notes at the end define each figure."
    )


def suite_section(ctx: ReportContext, doc: Doc) -> None:
    for suite, scenarios in ctx.by_suite().items():
        doc.h(2, f"Suite {suite}")
        doc.p(_headline(ctx, suite, scenarios))
        for scenario, rows in scenarios.items():
            _scenario_section(ctx, doc, suite, scenario, rows)


def anytime_section(ctx: ReportContext, doc: Doc) -> None:
    """Best-so-far cost against cycles: ``stop = "budget"`` cells, one figure per world."""
    groups: dict[tuple[str, str], dict[tuple[str, str], list[StoredTrial]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for t in ctx.trials:
        if not t.ok or t.config.get("stop") != "budget":
            continue
        wk = world_label(t.config) or t.result.scenario
        groups[(t.result.suite, wk)][(t.searcher_label, _resolution_label(t))].append(t)
    if not groups:
        return
    doc.h(2, "Best cost against cycles (stop = budget)")
    doc.p(
        "The paper's Fig. 7 (wide corridor) and Fig. 8 (thin corridor): the best cost found "
        "so far, over trials, for each searcher and control resolution; left the mean, "
        "right the median with the interquartile band."
    )
    for (suite, wk), g in groups.items():
        sample = next(iter(g.values()))[0]
        fig_id = {"wide": "fig7", "thin": "fig8"}.get(_preset(sample) or "", "anytime")
        scen = sorted({t.result.scenario for ts in g.values() for t in ts})
        title = f"{', '.join(scen)}: best-so-far cost ({wk})"
        png = anytime_figure(ctx.figs, suite, title, fig_id, dict(g))
        if png is not None:
            label = {"fig7": "Fig. 7 analogue", "fig8": "Fig. 8 analogue"}.get(fig_id, "Anytime")
            doc.img(png, f"{label}: {title}")
        rows = []
        for (searcher, res), ts in g.items():
            best = np.array([t.result.best_cost for t in ts])
            rows.append(
                [
                    searcher,
                    res or "-",
                    str(len(ts)),
                    fmt(ts[0].result.budget),
                    fmt(float(np.mean(best))),
                    fmt(float(np.median(best))),
                ]
            )
        doc.table(
            ["searcher", "resolution", "runs", "budget", "mean final best cost", "median"], rows
        )


def drive_section(ctx: ReportContext, doc: Doc) -> None:
    """Closed-loop drives (``harness/report/drives.py``)."""
    drive_report.add_section(doc, ctx.figs, ctx.drives)


def paper_real_world_section(ctx: ReportContext, doc: Doc) -> None:
    rows, fidelity = _paper_table(ctx)
    if not rows:
        return
    doc.h(2, "The paper's real-world numbers beside the measured ones")
    doc.p(
        "Paper: Davies et al., section 4 (mean cycles to the global minimum over 100 trials; "
        "mean minimum cost). Measured: cycles to target `global` (the mean with its interval; "
        "ERT when runs were censored), the mean number of distinct configurations those cycles "
        "evaluated, and the mean of each corridor's global minimum (tabulated exactly). Each "
        "rrhc variant is its own row against the paper's one rrhc figure: `rrhc[memory=True]` "
        "does not evaluate a configuration twice, which is the paper's count if it did not "
        "count re-evaluations as cycles."
    )
    doc.table(
        [
            "corridor",
            "control",
            "searcher",
            "paper cycles",
            "measured cycles",
            "success",
            "distinct configs",
            "paper x rrhc",
            f"measured x {REFERENCE} [95% CI]",
            "paper min cost",
            "measured min cost",
            "scenario",
        ],
        rows,
    )
    if fidelity:
        variants = list(dict.fromkeys(v for *_, ratios, _ in fidelity for v in ratios))
        doc.p(
            "Which rrhc did the paper count? Each variant's measured cycles over the paper's "
            "rrhc figure (1x would be an exact match; the measured mean is that of these trials "
            "and corridors, with the interval in the table above):"
        )
        doc.table(
            ["corridor", "control", "paper rrhc", *(f"{v} / paper" for v in variants), "nearer"],
            [
                [p, r, paper, *(fmt(ratios[v]) + "x" if v in ratios else "-" for v in variants), n]
                for p, r, paper, ratios, n in fidelity
            ],
        )


def notes_section(ctx: ReportContext, doc: Doc) -> None:
    doc.h(2, "Notes")
    items = [
        "**mean** cycles to the target: censored runs count at their budget, so with any "
        "censored run it is a lower bound (`≥`, budget beside it) and no interval is drawn "
        "around it; otherwise its 95% bootstrap interval (BCa, 9999 resamples, seeded).",
        "**median**: censored runs count as +∞; past the budget (`>B`) when the middle run "
        "was censored.",
        "**mean / n_config**: the paper's plotted metric (Eq. 2), exact for any n_config.",
        "**ERT** (expected running time, COCO): sum over runs of min(cycles, budget) / number "
        "of successes; an estimate with or without censoring; `∞` when no run succeeded. "
        "Interval: bootstrap percentile over runs (`∞` at the top when a resample has no "
        "success).",
        "**success**: runs that reached the target within the budget, with the 95% Wilson "
        "score interval.",
        f"**{REFERENCE} speed-up**: paired by trial index (same world and heuristic instance). "
        "Without censoring, the ratio of mean cycles with a paired BCa bootstrap interval; with "
        "censoring on either side, the ratio of ERTs (marked ERT) with a paired percentile "
        "bootstrap interval; `≥…x ERT (none reached)` when the searcher never reached the "
        "target (the next run would be its first success, so its ERT is at least all cycles "
        "spent).",
        "**K**: configurations meeting the target (ties); random and grid search depend on it "
        "more than on their method. `unknown` when it was not counted.",
        "**Coincident targets**: two targets with the same K and the same first hit in every "
        "trial of every searcher are one result; they are shown as one row (`0, 0.05`), one "
        "figure panel (`0 = 0.05`), with a sentence under the table.",
    ]
    items += list(dict.fromkeys(ctx.notes))
    doc.ul(items)


def failed_section(ctx: ReportContext, doc: Doc) -> None:
    failed = [t for t in ctx.trials if not t.ok]
    if not failed:
        return
    doc.h(2, f"Failed trials ({len(failed)})")
    doc.p(
        "A plugin raised in these trials; they are left out of the statistics above and run "
        "again by the next `hillbench run` of the suite."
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


def figures_section(ctx: ReportContext, doc: Doc) -> None:
    if ctx.figs.png:
        doc.h(2, "Figures")
        doc.ul([f"`{os.path.relpath(p, ctx.out)}` (+ `.svg`)" for p in ctx.figs.png])


#: The report's sections in order; pass ``sections=`` to ``build_report`` to add one.
SECTIONS: list[Section] = [
    intro_section,
    suite_section,
    anytime_section,
    drive_section,
    paper_real_world_section,
    notes_section,
    failed_section,
    figures_section,
]


# -- the parts of a suite's section -----------------------------------------------------------


def _searchers_text(names: list[str]) -> str:
    return " and ".join(", ".join(names).rsplit(", ", 1)) if names else "nothing"


def _cycles_text(s: TargetStats) -> str:
    """What one searcher needed: the mean with its interval, or the ERT when censored."""
    if not s.censored:
        return f"{mean_text(s, ci=True)} cycles on average"
    return (
        f"ERT {ert_text(s, ci=True)} cycles ({s.successes}/{s.trials} reached the target "
        f"within the budget of {fmt(s.budget)})"
    )


def _headline(ctx: ReportContext, suite: str, scenarios: dict[str, list[TargetStats]]) -> str:
    rows = [s for rs in scenarios.values() for s in rs if s.trials]
    if not rows:
        return "No trial of this suite ran to completion."
    searchers = list(dict.fromkeys(s.searcher for s in rows))
    cells = {(s.scenario, s.cell_label) for s in rows}
    trials = max(s.trials for s in rows)
    text = (
        f"Compared {_searchers_text(searchers)} on {len(cells)} cell(s) of "
        f"{len(scenarios)} scenario(s), up to {trials} trials per cell and searcher."
    )
    refs = [s for s in rows if s.searcher == REFERENCE]
    if not refs or len(searchers) < 2:
        return text
    # the main result: the largest space (the paper's point is how searchers scale with it)
    main = max(refs, key=lambda s: (s.n_config, s.scenario, -len(s.targets)))
    others = [
        (s, ctx.speedup(s))
        for s in rows
        if s.group == main.group and s.searcher != REFERENCE and ctx.speedup(s) is not None
    ]
    text += (
        f" In the largest space ({main.scenario} {main.cell_label}, n_config "
        f"{fmt(main.n_config)}, target {target_text(main)}), {REFERENCE} needed "
        f"{_cycles_text(main)}"
    )
    if others:
        text += "; " + "; ".join(
            f"{searcher_text(s)} {speedup_text(u, ci=True)} as many" for s, u in others
        )
    text += "."
    spans = []
    for name in searchers:
        ups = [u for u in ctx.ups.values() if u.suite == suite and u.searcher == name]
        ups = [u for u in ups if not math.isnan(u.ratio)]
        if name == REFERENCE or not ups:
            continue
        lo, hi = min(ups, key=lambda u: u.ratio), max(ups, key=lambda u: u.ratio)
        spans.append(
            f"{name} / {REFERENCE} from {speedup_text(lo)} ({lo.scenario} {lo.cell_label}) "
            f"to {speedup_text(hi)} ({hi.scenario} {hi.cell_label})"
        )
    if spans:
        text += " Over all cells and targets: " + "; ".join(spans) + "."
    return text


def _values(rows: list[TargetStats], get: Callable[[dict], Any]) -> list[Any]:
    vals = []
    for s in rows:
        v = get(s.config or {})
        if v is not None and v not in vals:
            vals.append(v)
    try:
        return sorted(vals)
    except TypeError:
        return vals


def _listing(vals: list[Any], what: str) -> str:
    if not vals:
        return ""
    if len(vals) == 1:
        return f"{what} {vals[0]}"
    return f"{what} ∈ {{{', '.join(str(v) for v in vals)}}}"


def _describe(rows: list[TargetStats]) -> str:
    """What a scenario is: landscape or world, f, ndim, ndiv, budget, targets, K."""
    cfg = rows[0].config or {}
    if not cfg:
        return ""

    def comp(c):
        if not c:
            return ""
        opts = ", ".join(f"{k}={v}" for k, v in sorted((c.get("options") or {}).items()))
        return f"`{c['name']}`" + (f" ({opts})" if opts else "")

    heuristics = list(dict.fromkeys(comp(s.config.get("heuristic")) for s in rows if s.config))
    worlds = list(dict.fromkeys(comp(s.config.get("world")) for s in rows if s.config))
    worlds = [w for w in worlds if w]
    parts = []
    if worlds:
        parts.append(
            f"World {' / '.join(worlds)}, simulator {comp(cfg.get('simulator'))}, "
            f"heuristic {' / '.join(heuristics)}."
        )
    else:
        parts.append(
            f"Landscape {' / '.join(heuristics)} through simulator {comp(cfg.get('simulator'))}."
        )
    ndims = _values(rows, lambda c: c.get("space", {}).get("ndim"))
    ndivs = _values(rows, lambda c: c.get("space", {}).get("ndiv"))
    lows = _values(rows, lambda c: c.get("space", {}).get("low"))
    highs = _values(rows, lambda c: c.get("space", {}).get("high"))
    n_configs = sorted({s.n_config for s in rows})
    space = ", ".join(x for x in (_listing(ndims, "ndim"), _listing(ndivs, "ndiv")) if x)
    bounds = f" in [{lows[0]}, {highs[0]}]" if len(lows) == len(highs) == 1 else ""
    nc = (
        fmt(n_configs[0]) if len(n_configs) == 1 else f"{fmt(n_configs[0])} to {fmt(n_configs[-1])}"
    )
    parts.append(f"Control space: {space}{bounds}; n_config {nc}.")
    targets = list(dict.fromkeys(t for s in rows for t in s.targets))
    ks = list(dict.fromkeys(K_text(s) for s in rows if s.trials))
    ktext = f"K {ks[0]} in every cell" if len(ks) == 1 else f"K {', '.join(ks)} by cell"
    parts.append(f"Targets {', '.join(targets)}; {ktext}.")
    budgets = sorted({s.budget for s in rows})
    btext = fmt(budgets[0]) if len(budgets) == 1 else f"{fmt(budgets[0])} to {fmt(budgets[-1])}"
    stops = {s.config.get("stop", "targets") for s in rows if s.config}
    stop = (
        "every trial runs to its budget"
        if stops == {"budget"}
        else "a trial stops when it has reached every target"
    )
    trials = sorted({s.trials for s in rows})
    ttext = str(trials[0]) if len(trials) == 1 else f"{trials[0]} to {trials[-1]}"
    parts.append(f"Budget {btext} cycles per trial; {stop}; {ttext} trials per cell and searcher.")
    return " ".join(parts)


def _scenario_section(
    ctx: ReportContext, doc: Doc, suite: str, scenario: str, rows: list[TargetStats]
) -> None:
    doc.h(3, scenario)
    what = _describe(rows)
    if what:
        doc.p(what)
    swept = list(dict.fromkeys(k for r in rows for k in r.cell))
    placed: list[tuple[Path, str]] = []
    for key in swept:
        _sweep_section(ctx, doc, suite, scenario, rows, key, swept, placed)
    png = ecdf_figure(ctx.figs, suite, scenario, rows)
    if png is not None:
        n_cells = len({r.cell_label for r in rows})
        what = f"pooled over its {n_cells} cells" if ecdf_pooled(n_cells) else "per cell"
        placed.append((png, f"Runtime ECDFs {what} and target ({scenario})"))
    head, body = _stats_table(ctx, rows)
    doc.table(head, body)
    for sentence in coincidence_notes(rows):
        doc.p(sentence)
    if any(r.same_as for r in rows) and _is_bowl(rows):
        ctx.notes.append(_dyadic_note(rows))
    if any(r.exact for r in rows):
        doc.p(
            "Rows marked **(exact)** were not simulated: their cycles come from the searcher's "
            "closed form (the scenario's run_length). Grid refinement's fixed visiting order "
            "gives each trial's cycles exactly; random search's first hit is geometric "
            "(p = K / n_config) with replacement and negative hypergeometric without, so its "
            "trials are draws from the exact law. Tests hold both to simulation wherever both "
            "fit. Figures draw these points as diamonds."
        )
    if any(not r.K for r in rows if r.trials):
        ctx.notes.append(
            "**K unknown** in some cells: the configurations meeting the target were not "
            "counted (the exact count was out of its work bound). Random and grid search "
            "depend on K, so read those rows with care."
        )
    for png, caption in placed:
        doc.img(png, caption)


def _sweep_section(
    ctx: ReportContext,
    doc: Doc,
    suite: str,
    scenario: str,
    rows: list[TargetStats],
    key: str,
    swept: list[str],
    placed: list[tuple[Path, str]],
) -> None:
    """The figures of a scenario's sweep of ``key`` (added to ``placed``, drawn after its
    table), with the paper's claims about it on the bowl."""
    if key not in SWEEP_FIGURES or len({r.cell.get(key) for r in rows}) < 2:
        return
    others = [k for k in swept if k != key]
    combos: dict[str, list[TargetStats]] = defaultdict(list)
    for r in rows:
        combos[",".join(f"{k}={r.cell.get(k)}" for k in others)].append(r)
    drawn = _spread(list(combos), SWEEP_FIGURES_EACH)
    if len(drawn) < len(combos):
        _fig_id, short = SWEEP_FIGURES[key]
        doc.p(
            f"The {short} sweep is drawn for {len(drawn)} of the {len(combos)} settings "
            f"held fixed ({'; '.join(drawn)}), spread over their range; the table below "
            f"has every cell."
        )
    for label in drawn:
        crow = combos[label]
        fixed = _fixed_text(crow[0].config, key) + (f", {label}" if label else "")
        png = sweep_figure(ctx.figs, suite, scenario, key, label, crow, fixed)
        if png is not None:
            fig_id, short = SWEEP_FIGURES[key]
            placed.append(
                (
                    png,
                    f"{fig_id.replace('fig', 'Fig. ')} analogue: mean cycles / n_config "
                    f"against {short} ({scenario}{', ' + label if label else ''})",
                )
            )
    if _is_bowl(rows) and key in PAPER_CLAIMS:
        _claims(ctx, doc, key, rows)


def _spread(items: list[str], most: int) -> list[str]:
    """At most ``most`` of ``items``, evenly spread from the first to the last."""
    if len(items) <= most:
        return items
    picks = sorted({round(k * (len(items) - 1) / (most - 1)) for k in range(most)})
    return [items[k] for k in picks]


def _is_bowl(rows: list[TargetStats]) -> bool:
    return all((s.config.get("heuristic") or {}).get("name") == "bowl-cosine" for s in rows)


def _claims(ctx: ReportContext, doc: Doc, key: str, rows: list[TargetStats]) -> None:
    """The paper's section 3 claim for this sweep beside the measured speed-ups."""
    others = [s for s in dict.fromkeys(r.searcher for r in rows) if s != REFERENCE]
    by_value: dict[tuple, dict[str, Speedup | None]] = defaultdict(dict)
    exact: set[tuple] = set()  # (value, target, searcher) whose run lengths were computed
    for r in rows:
        if r.searcher != REFERENCE:
            by_value[(r.cell.get(key), target_text(r))][r.searcher] = ctx.speedup(r)
            if r.exact:
                exact.add((r.cell.get(key), target_text(r), r.searcher))
    if not by_value or not others:
        return
    short = SWEEP_FIGURES[key][1]
    body = []
    for (v, target), ups in sorted(by_value.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        body.append(
            [
                str(v),
                target,
                *(
                    speedup_text(ups.get(o), ci=True)
                    + (" (exact)" if (v, target, o) in exact else "")
                    for o in others
                ),
            ]
            + [PAPER_CLAIMS[key](v)]
        )
    doc.p(
        f"The paper's claim for this sweep (section 3) beside the measured {REFERENCE} speed-ups:"
    )
    doc.table([short, "target", *(f"{o} / {REFERENCE}" for o in others), "paper"], body)
    if key == "heuristic.f":
        for o in others:
            for target in dict.fromkeys(t for _, t in by_value):
                seq = [
                    ups[o].ratio
                    for (v, t), ups in sorted(by_value.items(), key=lambda kv: kv[0][0])
                    if t == target and ups.get(o) is not None
                ]
                if len(seq) >= 2:
                    shrinks = all(b <= a for a, b in zip(seq, seq[1:], strict=False))
                    doc.p(
                        f"{o} / {REFERENCE}, target {target}: from {fmt(seq[0])}x to "
                        f"{fmt(seq[-1])}x as f grows; "
                        + ("it shrinks at every step." if shrinks else "not monotone in f.")
                    )


def _one_axis_costs(f: float, ndiv: int, low: float, high: float) -> tuple[float, float]:
    """(grid step, the lowest Eq. 1 cost of a configuration off the centre along one axis)."""
    h = (high - low) / 2**ndiv
    x = np.arange(1, 2**ndiv + 1) * h
    c = 0.05 * f * f * x * x - np.cos(2 * np.pi * f * x) + 1
    return h, float(c.min())


def _dyadic_note(rows: list[TargetStats]) -> str:
    """Why 0.05 coincides with 0 on the paper's grids (Eq. 1 on dyadic grids)."""
    cases = set()
    for s in rows:
        space = s.config.get("space", {})
        f = (s.config.get("heuristic") or {}).get("options", {}).get("f")
        ndiv = space.get("ndiv")
        if s.same_as and f is not None and ndiv is not None:
            cases.add((f, ndiv, space.get("low", 0.0), space.get("high", 1.0)))
    detail = "; ".join(
        f"f={f}, ndiv={n}: {fmt(_one_axis_costs(f, n, lo, hi)[1])}"
        for f, n, lo, hi in sorted(cases)[:8]
    )
    return (
        "**The 0.05 benchmark on dyadic grids.** Eq. 1 is a sum over axes of "
        "0.05 f² x² − cos(2π f x) + 1 (x: the offset from the centre d, which is a grid point). "
        "Along one axis it dips to 0.05 or below only at x = 0 and in a window of width about "
        "0.005/f just inside x = ±1/f (the secondary minima, cost 0.0499); a second axis off "
        "the centre adds about as much again. On a grid of step 2^-ndiv those windows hold a "
        "configuration only when the grid is very fine or 1/f is a multiple of the step (f a "
        "power of two). The cheapest configuration other than d along one axis costs"
        + (f" ({detail})" if detail else "")
        + ", more than 0.05: d alone meets 0.05, as it alone meets 0, so K = 1 for both and "
        "every search reaches both at the same cycle. The paper saw smaller gaps at 0.05 than at "
        "0; on these grids the two benchmarks cannot differ."
    )


def _recording_link(ctx: ReportContext, r: TargetStats) -> Cell:
    files = ctx.recs.find(r.suite, r.scenario, r.cell_label, r.searcher)
    if not files:
        return "-"
    if len(files) == 1:
        return (files[0].stem, os.path.relpath(files[0], ctx.out))
    return (f"{len(files)} files", os.path.relpath(files[0].parent, ctx.out))


def _stats_table(ctx: ReportContext, rows: list[TargetStats]) -> tuple[list[str], list[list[Cell]]]:
    head = [
        "cell",
        "target",
        "searcher",
        "n_config",
        "K",
        "success [95% CI]",
        "mean cycles [95% CI]",
        "median",
        "mean / n_config",
        "ERT [95% CI]",
        f"{REFERENCE} speed-up [95% CI]",
        "recordings",
    ]
    cells = list(dict.fromkeys(r.cell_label for r in rows))
    targets = list(dict.fromkeys(r.target for r in rows))
    # searchers side by side for each cell and target: the comparison the table is for
    ordered = sorted(rows, key=lambda r: (cells.index(r.cell_label), targets.index(r.target)))
    body: list[list[Cell]] = []
    for r in ordered:
        body.append(
            [
                r.cell_label,
                target_text(r),
                searcher_text(r),
                fmt(r.n_config),
                K_text(r),
                success_text(r, ci=True),
                mean_text(r, ci=True),
                median_text(r),
                per_config_text(r, ci=True),
                ert_text(r, ci=True),
                speedup_text(ctx.speedup(r), ci=True),
                _recording_link(ctx, r),
            ]
        )
    if all(row[-1] == "-" for row in body):  # no recordings of this scenario: no column
        head, body = head[:-1], [row[:-1] for row in body]
    return head, body


def _paper_cells(ctx: ReportContext) -> dict[tuple, tuple[str, str]]:
    meta: dict[tuple, tuple[str, str]] = {}
    for t in ctx.trials:
        preset = _preset(t)
        res = resolution_name(t.config)
        if preset and res:
            meta[(t.result.suite, t.result.scenario, t.cell_label)] = (preset, res)
    return meta


def _paper_table(ctx: ReportContext) -> tuple[list[list[Cell]], list[tuple]]:
    """Rows: corridor, resolution, searcher, paper and measured cycles, ratios, min cost."""
    meta = _paper_cells(ctx)
    if not meta:
        return [], []
    distinct: dict[tuple, list[int]] = defaultdict(list)
    for t in ctx.trials:
        if t.ok:
            key = (t.result.suite, t.result.scenario, t.cell_label, t.searcher_label)
            distinct[key].append(t.result.distinct)
    best: dict[tuple[str, str, str], TargetStats] = {}
    for s in ctx.rows:
        m = meta.get((s.suite, s.scenario, s.cell_label))
        base = s.searcher.split("[")[0]
        if m is None or "global" not in s.targets or base not in PAPER_SEARCHERS or not s.trials:
            continue
        key = (*m, s.searcher)
        cur = best.get(key)
        # the cell with most runs; between equals the one that stops at the targets
        rank = (s.trials, s.config.get("stop") == "targets")
        if cur is None or rank > (cur.trials, cur.config.get("stop") == "targets"):
            best[key] = s
    rows: list[list[Cell]] = []
    closer: list[tuple] = []  # (corridor, control, paper rrhc, {variant: measured/paper}, nearest)
    for (preset, res), paper in PAPER_REAL_WORLD.items():
        here = sorted(
            (s for (p, r, _), s in best.items() if (p, r) == (preset, res)),
            key=lambda s: (PAPER_SEARCHERS.index(s.searcher.split("[")[0]), s.searcher),
        )
        rrhc_rows = []
        for s in here:
            base = s.searcher.split("[")[0]
            p_cycles = paper["cycles"][base]
            stop_targets = s.config.get("stop") == "targets"
            d = distinct.get((s.suite, s.scenario, s.cell_label, s.searcher), [])
            measured = s.mean if not s.censored else s.ert
            if base == "rrhc":
                rrhc_rows.append((s.searcher, measured / p_cycles))
            rows.append(
                [
                    preset,
                    res,
                    searcher_text(s),
                    fmt(p_cycles),
                    mean_text(s, ci=True) if not s.censored else "ERT " + ert_text(s, ci=True),
                    success_text(s, ci=True),
                    fmt(float(np.mean(d))) if d and stop_targets else "-",
                    fmt(p_cycles / paper["cycles"]["rrhc"]) + "x" if base != "rrhc" else "-",
                    speedup_text(ctx.speedup(s), ci=True),
                    fmt(paper["min_cost"]),
                    fmt(float(np.nanmean(s.target_values))) if s.target_values.size else "-",
                    s.scenario,
                ]
            )
        if len(rrhc_rows) > 1:
            nearest = min(rrhc_rows, key=lambda x: abs(math.log(x[1])) if x[1] > 0 else math.inf)
            closer.append((preset, res, fmt(paper["cycles"]["rrhc"]), dict(rrhc_rows), nearest[0]))
    return rows, closer


# -- the report ------------------------------------------------------------------------------


def build_report(
    store: ResultsStore,
    out: str | Path,
    suites: list[str] | None = None,
    recordings: list[Path] | None = None,
    sections: list[Section] | None = None,
) -> ReportPaths:
    """Write ``report.md``, ``report.html`` and ``figures/`` under ``out``; return their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figdir = out / "figures"
    roots = recordings or _recording_roots(store)
    parts = _key_parts(store, suites, roots) if sections is None else None
    key = _digest(parts) if parts is not None else None
    same, why = _unchanged(out, key, parts)
    if same is not None:  # nothing it shows has changed since it was written: keep it
        return same
    (out / REPORT_STAMP).unlink(missing_ok=True)  # until this one is whole
    if figdir.is_dir():  # a stale figure of ours would mislead; anything else is left alone
        for old in figdir.iterdir():
            ours = (*FIGURE_PREFIXES, drive_report.FIGURE_PREFIX)
            if old.suffix in (".png", ".svg") and old.name.startswith(ours):
                old.unlink()
    trials = store.load_latest(suites)

    # closed-loop drives have their own section; a failed one (no drive) counts there too
    drives = [t for t in trials if is_drive(t)]
    rows, ups = table_rows([t for t in trials if not is_drive(t)])
    ctx = ReportContext(
        store=store,
        out=out,
        trials=trials,
        rows=rows,
        ups=ups,
        drives=drives,
        figs=Figures(figdir),
        recs=_Recordings(roots),
    )
    doc = Doc()
    title = "hillbench report"
    doc.h(1, title)
    for section in SECTIONS if sections is None else sections:
        section(ctx, doc)
    ctx.figs.close()
    md_path = out / "report.md"
    html_path = out / "report.html"
    md_path.write_text(_render_md(doc, out))
    html_path.write_text(_render_html(doc, out, title))
    paths = ReportPaths(
        md_path, html_path, figdir, list(ctx.figs.png), list(ctx.figs.svg), redrawn=why
    )
    if key is not None:
        stamp = {
            "key": key,
            "parts": parts,
            "png": [p.name for p in paths.images],
            "svg": [p.name for p in paths.svgs],
        }
        (out / REPORT_STAMP).write_text(json.dumps(stamp))
    return paths


#: beside report.md: what the report was drawn from, so an unchanged one is not redrawn
REPORT_STAMP = ".report-key.json"
#: the modules whose code shapes the report (their source is part of its key)
_REPORT_MODULES = (
    "report.document",
    "report.figures",
    "report.text",
    "report.stats",
    "report.drives",
    "specs",
    "store.database",
)


def _key_parts(store: ResultsStore, suites: list[str] | None, roots: list[Path]) -> dict:
    """Hashes of everything the report shows, by part: the code that draws it (``code``), each
    suite's latest plan (``plan``: names and identities, not the run's number, so a resume
    that ran nothing keeps it; the state of each listed trial) and the recordings it may link
    (``recordings``: those of its suites only, by absolute path, so another suite's recording
    or another working directory's ``recordings/`` neither redraws it nor is missed)."""
    import hashlib
    import importlib

    code = hashlib.sha256()
    for name in _REPORT_MODULES:
        module = importlib.import_module(f"harness.{name}")
        code.update(Path(module.__file__).read_bytes())
    plan = hashlib.sha256()
    shown: set[str] = set()
    for row in store.plan_state(suites):
        plan.update(repr(row).encode())
        shown.add(_norm(row[0]))
    recs = hashlib.sha256()
    for root in roots:
        if root.is_dir():
            for f in sorted(root.glob("*/*/*/*/*.rrd")):
                if _norm(f.relative_to(root).parts[0]) in shown:
                    recs.update(str(f.resolve()).encode())
    return {"code": code.hexdigest(), "plan": plan.hexdigest(), "recordings": recs.hexdigest()}


def _digest(parts: dict) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def _report_key(store: ResultsStore, suites: list[str] | None, roots: list[Path]) -> str:
    """One hash of :func:`_key_parts`: what ``.report-key.json`` holds."""
    return _digest(_key_parts(store, suites, roots))


def _unchanged(
    out: Path, key: str | None, parts: dict | None = None
) -> tuple[ReportPaths | None, str]:
    """(the report already in ``out``, ``""``) when it was drawn from ``key`` and is all there;
    else (None, why it is drawn again: ``new``, the parts of the key that changed, or the
    files that are missing)."""
    if key is None:
        return None, "new"
    try:
        stamp = json.loads((out / REPORT_STAMP).read_text())
    except (OSError, ValueError):
        return None, "new"
    if not isinstance(stamp, dict):
        return None, "new"
    if stamp.get("key") != key:
        old = stamp.get("parts")
        if not isinstance(old, dict) or parts is None:
            return None, "key"
        return None, ", ".join(k for k in parts if old.get(k) != parts[k]) or "key"
    figdir = out / "figures"
    paths = ReportPaths(
        out / "report.md",
        out / "report.html",
        figdir,
        [figdir / n for n in stamp.get("png", [])],
        [figdir / n for n in stamp.get("svg", [])],
        redrawn="",
    )
    files = [paths.md, paths.html, *paths.images, *paths.svgs]
    return (paths, "") if all(f.is_file() for f in files) else (None, "files")


def _preset(t: StoredTrial) -> str | None:
    """``wide`` / ``thin`` for a corridor trial, from the world's options or the names."""
    return corridor_preset(t.config, t.result.scenario, t.cell_label)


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
    return resolution_label(t.config, named=_preset(t) is not None)
