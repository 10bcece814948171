"""The field's data formats, written from the results store: COCO's (cocopp) and IOHprofiler's
(IOHanalyzer, iohinspector).

Design notes: docs/design-notes.md, `harness.store.field_formats`.
"""

from __future__ import annotations

import json
import math
import re
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from harness.errors import HillbenchError
from harness.specs import cell_label
from harness.store.database import StoredTrial

FIELD_FORMATS = ("coco", "iohprofiler")
#: BBOB's function names as IOHexperimenter spells them (its file names carry them)
BBOB_NAMES = (
    "Sphere",
    "Ellipsoid",
    "Rastrigin",
    "BuecheRastrigin",
    "LinearSlope",
    "AttractiveSector",
    "StepEllipsoid",
    "Rosenbrock",
    "RosenbrockRotated",
    "EllipsoidRotated",
    "Discus",
    "BentCigar",
    "SharpRidge",
    "DifferentPowers",
    "RastriginRotated",
    "Weierstrass",
    "Schaffers10",
    "Schaffers1000",
    "GriewankRosenBrock",
    "Schwefel",
    "Gallagher101",
    "Gallagher21",
    "Katsuura",
    "LunacekBiRastrigin",
)
#: the cell keys that are the problem's function and dimension, not a setting of the algorithm
_PROBLEM_KEYS = ("heuristic.function", "space.ndim")
#: COCO's header line of a run in .dat and .tdat (cocopp and iohinspector parse its columns)
_COCO_HEADER = (
    "% f evaluations | g evaluations | best noise-free fitness - Fopt ({fopt:.12e}) + sum g_i+ "
    "| measured fitness | best measured fitness or single-digit g-values | {xs}\n"
)


@dataclass(frozen=True)
class Run:
    """One stored trial as the field's formats see it."""

    suite: str  # hillbench's suite: one output folder each
    algorithm: str
    function: int
    function_name: str
    dim: int
    instance: int
    f_opt: float
    f_opt_from: str  # "f_opt", "global" or "zero"
    evaluations: int  # the cycles the trial spent
    trace: tuple[tuple[int, float], ...]  # (cycle, best cost) at every improvement
    info: str  # the algorithm's description: searcher and options


def problem_of(trial: StoredTrial) -> tuple[int | None, int, float, str]:
    """(BBOB function id or None, instance id, F_opt, where F_opt came from) of a trial."""
    r = trial.result
    inst = r.instance or {}
    function = inst.get("function") if inst.get("suite") == "bbob" else None
    instance = int(inst.get("coco_instance", inst.get("ioh_instance", r.trial + 1)))
    if isinstance(inst.get("f_opt"), int | float):
        return function, instance, float(inst["f_opt"]), "f_opt"
    glob = r.targets.get("global")
    if glob is not None and math.isfinite(glob.value):
        return function, instance, float(glob.value), "global"
    return function, instance, 0.0, "zero"


def runs_of(trials: Iterable[StoredTrial]) -> tuple[list[Run], list[str]]:
    """The exportable runs, and a note per kind of trial left out (failed ones, drives)."""
    kept, skipped = _exportable(trials)
    # non-BBOB cells: numbered after the suite's largest BBOB id, in first-seen order
    numbers: dict[tuple[str, str, str], int] = {}
    top: dict[str, int] = defaultdict(int)
    for t, fid, *_ in kept:
        if fid is not None:
            top[t.result.suite] = max(top[t.result.suite], int(fid))
    settings: dict[tuple[str, str, int, int], set[str]] = defaultdict(set)
    rows = []
    for t, fid, inst, f_opt, source in kept:
        r = t.result
        rest = {k: v for k, v in r.cell.items() if k not in _PROBLEM_KEYS}
        setting = f"{r.scenario} {cell_label(rest)}" if rest else r.scenario
        if fid is None:
            key = (r.suite, r.scenario, cell_label(rest))
            if key not in numbers:
                numbers[key] = top[r.suite] + 1 + sum(1 for k in numbers if k[0] == r.suite)
            fid, name = numbers[key], _slug(str((r.instance or {}).get("name", setting)))
        else:
            fid, name = int(fid), BBOB_NAMES[int(fid) - 1]
        dim = int(t.config["space"]["ndim"])
        settings[(r.suite, t.searcher_label, fid, dim)].add(setting)
        rows.append((t, fid, name, dim, inst, f_opt, source, setting))
    collide = {suite for (suite, *_), s in settings.items() if len(s) > 1}
    runs = []
    for t, fid, name, dim, inst, f_opt, source, setting in rows:
        r = t.result
        alg = t.searcher_label
        if r.suite in collide:
            alg = f"{alg} {setting}"
        runs.append(
            Run(
                suite=r.suite,
                algorithm=alg,
                function=fid,
                function_name=name,
                dim=dim,
                instance=inst,
                f_opt=f_opt,
                f_opt_from=source,
                evaluations=int(r.cycles),
                trace=tuple((int(c), float(v)) for c, v in r.trace),
                info=f"hillbench searcher {t.searcher_label} in {r.suite}/{setting}",
            )
        )
    notes = [f"left out {n} trial(s) {why}" for why, n in skipped.items()]
    return runs, notes


def _exportable(trials: Iterable[StoredTrial]):
    """The trials a run can be made of, with their problem (BBOB id, instance, f_opt, its
    source), and how many were left out, by why."""
    kept: list[tuple[StoredTrial, int | None, int, float, str]] = []
    skipped: dict[str, int] = defaultdict(int)
    for t in trials:
        r = t.result
        if not t.ok or r.error is not None:
            skipped["failed (a plugin raised)"] += 1
        elif r.drive is not None:
            skipped["closed-loop drives (one search per control step)"] += 1
        elif getattr(r, "run_length", "simulated") == "exact":
            skipped[
                "with an exact run length (their trace is known only below the loosest target; "
                'run them with run_length = "simulate" to export)'
            ] += 1
        elif not r.trace or r.trace[0][0] != 1:
            skipped["without an evaluation at cycle 1"] += 1
        else:
            kept.append((t, *problem_of(t)))
    return kept, skipped


def _slug(text: str) -> str:
    """A file-name-safe form: letters, digits and ``.=+-`` kept, the rest ``_``."""
    return re.sub(r"[^A-Za-z0-9.=+-]+", "_", text).strip("_") or "x"


def _lines(run: Run) -> list[tuple[int, float, float]]:
    """(evaluations, best cost, best cost - F_opt) at every improvement and at the last cycle."""
    out = [(c, v, v - run.f_opt) for c, v in run.trace]
    if out[-1][0] < run.evaluations:
        c, v, d = out[-1]
        out.append((run.evaluations, v, d))
    return out


def _grouped(runs: Sequence[Run]) -> dict[tuple[str, str], dict[int, dict[int, list[Run]]]]:
    """(suite, algorithm) -> function -> dimension -> runs, in the order given."""
    out: dict = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for run in runs:
        out[(run.suite, run.algorithm)][run.function][run.dim].append(run)
    return out


# -- COCO ------------------------------------------------------------------------------------


def write_coco(out: Path, runs: Sequence[Run]) -> list[Path]:
    """COCO's layout, per hillbench suite and algorithm: ``OUT/SUITE/ALG/bbobexp_fF.info`` and
    ``data_fF/bbobexp_fF_DIMD.dat`` (+ ``.tdat``, the same lines). Returns the algorithm folders.
    """
    from harness import __version__

    folders = []
    for (suite, alg), functions in _grouped(runs).items():
        folder = out / _slug(suite) / _slug(alg)
        folder.mkdir(parents=True, exist_ok=True)
        folders.append(folder)
        for fid, dims in functions.items():
            info = []
            for dim, group in dims.items():
                rel = f"data_f{fid}/bbobexp_f{fid}_DIM{dim}.dat"
                (folder / f"data_f{fid}").mkdir(exist_ok=True)
                text = "".join(_coco_run(run) for run in group)
                (folder / rel).write_text(text)
                (folder / rel).with_suffix(".tdat").write_text(text)
                name = group[0].function_name
                sources = sorted({run.f_opt_from for run in group})
                info.append(
                    f"suite = 'bbob', funcId = {fid}, DIM = {dim}, Precision = 1.000e-08, "
                    f"algId = '{alg.replace(chr(39), chr(34))}', "
                    f"coco_version = 'hillbench {__version__}', logger = 'bbob', "
                    f"data_format = 'bbob-new2'\n"
                    f"% {group[0].info}; function {name}; evaluations are search cycles; "
                    f"Fopt from {', '.join(sources)}\n"
                    + ", ".join(
                        [rel]
                        + [
                            f"{run.instance}:{run.evaluations}|{_lines(run)[-1][2]:.1e}"
                            for run in group
                        ]
                    )
                    + "\n"
                )
            (folder / f"bbobexp_f{fid}.info").write_text("".join(info))
    return folders


def _coco_run(run: Run) -> str:
    xs = " | ".join(f"x{i + 1}" for i in range(run.dim))
    nan = " ".join(["nan"] * run.dim)
    body = "".join(f"{c} 0 {d!r} {v!r} {v!r} {nan}\n" for c, v, d in _lines(run))
    return _COCO_HEADER.format(fopt=run.f_opt, xs=xs) + body


# -- IOHprofiler -----------------------------------------------------------------------------


def write_iohprofiler(out: Path, runs: Sequence[Run]) -> list[Path]:
    """IOHexperimenter's layout, per hillbench suite and algorithm:
    ``OUT/SUITE/ALG/IOHprofiler_fF_NAME.json`` and ``data_fF_NAME/IOHprofiler_fF_DIMD.dat``.
    Returns the algorithm folders."""
    from harness import __version__

    folders = []
    for (suite, alg), functions in _grouped(runs).items():
        folder = out / _slug(suite) / _slug(alg)
        folder.mkdir(parents=True, exist_ok=True)
        folders.append(folder)
        for fid, dims in functions.items():
            name = next(iter(dims.values()))[0].function_name
            scenarios = []
            for dim, group in dims.items():
                rel = f"data_f{fid}_{name}/IOHprofiler_f{fid}_DIM{dim}.dat"
                (folder / rel).parent.mkdir(exist_ok=True)
                (folder / rel).write_text("".join(_ioh_run(run) for run in group))
                scenarios.append(
                    {"dimension": dim, "path": rel, "runs": [_ioh_meta(r) for r in group]}
                )
            meta: dict[str, Any] = {
                "version": "0.4.2",  # the IOHexperimenter json layout this follows
                "suite": suite,
                "function_id": fid,
                "function_name": name,
                "maximization": False,
                "algorithm": {"name": alg, "info": next(iter(dims.values()))[0].info},
                "experiment_attributes": [{"writer": f"hillbench {__version__}"}],
                "attributes": ["evaluations", "raw_y"],
                "scenarios": scenarios,
            }
            (folder / f"IOHprofiler_f{fid}_{name}.json").write_text(json.dumps(meta, indent=1))
    return folders


def _ioh_run(run: Run) -> str:
    return "evaluations raw_y\n" + "".join(f"{c} {d!r}\n" for c, _, d in _lines(run))


def _ioh_meta(run: Run) -> dict[str, Any]:
    c, v = min(run.trace, key=lambda cv: (cv[1], cv[0]))
    return {
        "instance": run.instance,
        "evals": run.evaluations,
        "best": {"evals": c, "y": v - run.f_opt, "x": []},
    }


def write_field_format(
    out: str | Path, trials: Iterable[StoredTrial], fmt: str
) -> tuple[list[Path], list[str]]:
    """Write ``trials`` in ``fmt`` (``coco`` or ``iohprofiler``) under the directory ``out``.

    Returns the algorithm folders written and the notes on trials left out.
    """
    if fmt not in FIELD_FORMATS:
        raise HillbenchError(f"unknown field format {fmt!r}; use one of {', '.join(FIELD_FORMATS)}")
    runs, notes = runs_of(trials)
    if not runs:
        raise HillbenchError(
            f"--format {fmt}: no trial to export ({'; '.join(notes) or 'none stored'})"
        )
    writer = write_coco if fmt == "coco" else write_iohprofiler
    return writer(Path(out), runs), notes
