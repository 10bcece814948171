"""The per-cell table ``hillbench run`` prints: cycles to each target, normalised by n_config."""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from harness.trial import TrialResult

REFERENCE = "rrhc"


@dataclass
class Row:
    scenario: str
    cell: str
    target: str
    searcher: str
    n_config: int
    K: str
    trials: int
    successes: int
    failed: int
    mean: float  # censored runs counted at their budget: a lower bound when any is censored
    median: float  # inf when more than half are censored
    censored: bool

    @property
    def success_rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")

    @property
    def normalised(self) -> float:
        # true division of a float by an int never overflows, however large n_config is
        return self.mean / self.n_config if self.n_config < 2**1000 else 0.0


def _cell_label(cell: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in cell.items()) or "-"


def _searcher_label(r: TrialResult) -> str:
    if not r.searcher_options:
        return r.searcher
    return (
        r.searcher + "[" + ",".join(f"{k}={v}" for k, v in sorted(r.searcher_options.items())) + "]"
    )


def summarise(results: list[TrialResult]) -> list[Row]:
    groups: dict[tuple, list[TrialResult]] = defaultdict(list)
    order = []
    for r in results:
        for label in r.targets:
            key = (r.scenario, _cell_label(r.cell), label, _searcher_label(r))
            if key not in groups:
                order.append(key)
            groups[key].append(r)
    rows = []
    for key in order:
        rs = groups[key]
        ok = [r for r in rs if r.error is None]
        label = key[2]
        cyc = np.array(
            [
                r.targets[label].cycles if r.targets[label].cycles is not None else r.budget
                for r in ok
            ],
            dtype=float,
        )
        hit = np.array([r.targets[label].cycles is not None for r in ok], dtype=bool)
        ks = sorted({r.targets[label].K for r in ok if r.targets[label].K is not None})
        k_text = "?" if not ks else (str(ks[0]) if len(ks) == 1 else f"{ks[0]}-{ks[-1]}")
        if len(ok):
            srt = np.sort(np.where(hit, cyc, np.inf))
            median = float(np.median(srt)) if np.isfinite(srt[(len(srt) - 1) // 2]) else math.inf
            if math.isnan(median):
                median = math.inf
            mean = float(cyc.mean())
        else:
            mean = median = float("nan")
        rows.append(
            Row(
                scenario=key[0],
                cell=key[1],
                target=label,
                searcher=key[3],
                n_config=rs[0].n_config,
                K=k_text,
                trials=len(ok),
                successes=int(hit.sum()),
                failed=len(rs) - len(ok),
                mean=mean,
                median=median,
                censored=bool((~hit).any()),
            )
        )
    return rows


def speedups(rows: list[Row], reference: str = REFERENCE) -> dict[tuple, float]:
    """Mean cycles of each searcher divided by the reference's, per (scenario, cell, target)."""
    ref = {(r.scenario, r.cell, r.target): r for r in rows if r.searcher == reference}
    out = {}
    for r in rows:
        base = ref.get((r.scenario, r.cell, r.target))
        if base is not None and r.searcher != reference and base.mean > 0:
            out[(r.scenario, r.cell, r.target, r.searcher)] = r.mean / base.mean
    return out


def _count(n: int) -> str:
    """An exact integer, short (first four digits): 274625, 1.785e+07, even beyond floats."""
    if n <= 10**6:
        return str(n)
    digits = str(n)
    return f"{digits[0]}.{digits[1:4]}e+{len(digits) - 1:02d}"


def _num(x: float, censored: bool = False) -> str:
    if math.isinf(x):
        return "censored"
    if math.isnan(x):
        return "-"
    text = f"{x:.4g}" if abs(x) < 1e5 else f"{x:.3e}"
    return (">=" if censored else "") + text


def format_table(results: list[TrialResult]) -> str:
    drives = [r for r in results if r.drive is not None]  # closed loop: a table of their own
    if drives:
        from harness.drive_report import format_drives

        rest = [r for r in results if r.drive is None]
        return "\n\n".join(([format_table(rest)] if rest else []) + [format_drives(drives)])
    rows = summarise(results)
    ups = speedups(rows)
    refs = {(r.scenario, r.cell, r.target): r for r in rows if r.searcher == REFERENCE}
    head = [
        "scenario",
        "cell",
        "target",
        "searcher",
        "n_config",
        "K",
        "mean",
        "median",
        "mean/n_config",
        "success",
        "rrhc speed-up",
    ]
    lines = [head]
    for r in rows:
        up = ups.get((r.scenario, r.cell, r.target, r.searcher))
        ref = refs.get((r.scenario, r.cell, r.target))
        # a censored side makes the ratio an estimate from lower bounds: mark it
        rough = r.censored or (ref is not None and ref.censored)
        up_text = "-" if up is None else f"{up:.3g}x" + ("*" if rough else "")
        succ = f"{r.successes}/{r.trials}" + (f" ({r.failed} failed)" if r.failed else "")
        lines.append(
            [
                r.scenario,
                r.cell,
                r.target,
                r.searcher,
                _count(r.n_config),
                r.K,
                _num(r.mean, r.censored),
                _num(r.median),
                _num(r.normalised, r.censored) if not math.isnan(r.mean) else "-",
                succ,
                up_text,
            ]
        )
    widths = [max(len(str(row[i])) for row in lines) for i in range(len(head))]
    out = []
    for n, row in enumerate(lines):
        out.append("  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if n == 0:
            out.append("  ".join("-" * w for w in widths))
    if any(r.censored for r in rows):
        out.append(
            ">= : some runs hit the budget (censored, counted at the budget); "
            "* : ratio of such lower bounds"
        )
    return "\n".join(out)
