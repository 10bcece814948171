"""``hillbench export --format coco / iohprofiler`` read back by the field's own readers.

A small BBOB suite (3 functions x 2 dimensions x 3 searchers x 8 trials, budgets short enough
that some runs are censored) is run, exported in both formats, and loaded with cocopp (its
``DataSet.detERT`` and ``detEvals``) and iohinspector (``DataManager``, fixed-target running
times per run, ``aggregate_running_time``'s ERT and success count, ``get_data_ecdf``). Their
numbers must equal :mod:`harness.report.stats` on the same stored trials: ERT to relative 1e-9,
success counts and running times exactly.
"""

from __future__ import annotations

import math
import warnings
from collections import defaultdict

import numpy as np
import pytest
from helpers import bowl, scenario, serial_run, space, suite, write

from harness.cli import main
from harness.report.stats import runtime_ecdf, target_stats
from harness.store.database import ResultsStore

pytest.importorskip("cocoex")
iohinspector = pytest.importorskip("iohinspector")

#: precisions of the cross-checked targets: cocopp aligns its data at 10**(k/5), so these are
#: its own target levels (any other precision it would round to the next level below)
PRECISIONS = (10.0, 1.0, 0.1)
FUNCTIONS = (1, 8, 15)
NDIMS = (2, 3)
BUDGET = 150  # below n_config (289, 4913): no searcher exhausts its space before the budget

BBOB = scenario(
    "bbob", space=space(2, 4, -5.0, 5.0), simulator='"identity"',
    heuristic='{ name = "bbob", function = 1 }',
    targets=f'[{", ".join(f"{{ precision = {p} }}" for p in PRECISIONS)}, "global"]',
    budget=str(BUDGET), searchers='["rrhc", "random", "grid-refinement"]',
    sweep=f'{{ "heuristic.function" = {list(FUNCTIONS)}, "space.ndim" = {list(NDIMS)} }}',
)  # fmt: skip


def _cocopp():
    """cocopp's reader; importing cocopp tries to reach its web archive (no network here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import cocopp.pproc

    return cocopp.pproc


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("field")
    scen = write(tmp, suite("fieldcheck", 8, 19, BBOB))
    db = tmp / "r.sqlite"
    assert main(serial_run(scen, db, "--quiet")) == 0
    for fmt in ("coco", "iohprofiler"):
        assert main(["export", "--db", str(db), "--format", fmt, "--out", str(tmp)]) == 0
    with ResultsStore.open(db, create=False) as store:
        trials = store.load_latest()
    stats = {}
    for s in target_stats(trials):
        stats[(s.searcher, s.cell["heuristic.function"], s.cell["space.ndim"], s.target)] = s
    return tmp, trials, stats


def _hb(stats, alg, fid, dim, p):
    return stats[(alg, fid, dim, f"f_opt+{p:g}")]


def test_the_suite_has_censored_and_solved_runs(exported):
    """Otherwise the ERT comparisons would not test the censoring both readers handle."""
    _, _, stats = exported
    rows = [s for k, s in stats.items() if k[3] != "global"]
    assert any(0 < s.successes < s.trials for s in rows)
    assert any(s.successes == s.trials for s in rows)
    assert any(s.successes == 0 for s in rows)


def test_cocopp_reads_the_same_ert_and_successes(exported):
    tmp, _, stats = exported
    pproc = _cocopp()
    checked = 0
    for alg in ("rrhc", "random", "grid-refinement"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # fewer than 15 instances: cocopp says so
            dsl = pproc.DataSetList(str(tmp / "coco" / "fieldcheck" / alg))
        assert sorted((ds.funcId, ds.dim) for ds in dsl) == sorted(
            (f, d) for f in FUNCTIONS for d in NDIMS
        )
        for ds in dsl:
            erts = ds.detERT(list(PRECISIONS))
            evals = ds.detEvals(list(PRECISIONS))
            for p, e, runs in zip(PRECISIONS, erts, evals, strict=True):
                hb = _hb(stats, alg, ds.funcId, ds.dim, p)
                assert ds.algId == alg and len(runs) == hb.trials
                assert int(np.isfinite(runs).sum()) == hb.successes
                assert sorted(runs[np.isfinite(runs)].tolist()) == sorted(
                    hb.runtimes[hb.hits].tolist()
                )
                if math.isinf(hb.ert):
                    assert math.isinf(e)
                else:
                    assert e == pytest.approx(hb.ert, rel=1e-9)
                checked += 1
    assert checked == 3 * len(FUNCTIONS) * len(NDIMS) * len(PRECISIONS)


def _ioh_data(tmp):
    dm = iohinspector.DataManager()
    dm.add_folder(str(tmp / "iohprofiler" / "fieldcheck"))
    return dm.load(monotonic=True, include_meta_data=True)


def test_iohinspector_reads_the_same_running_times_ert_and_successes(exported):
    import polars as pl
    from iohinspector.align import align_data
    from iohinspector.metrics import aggregate_running_time

    tmp, _, stats = exported
    data = _ioh_data(tmp)
    checked = 0
    for (alg, fid, dim), sub in _groups(data, pl):
        for p in PRECISIONS:
            hb = _hb(stats, alg, fid, dim, p)
            t = p + 1e-9  # hillbench's tolerance: reached at cost - f_opt <= p + tol
            per_run = align_data(
                sub, [t], group_cols=["data_id"], x_col="raw_y", y_col="evaluations",
                silence_warning=True,
            )  # fmt: skip
            rt = per_run["evaluations"].to_numpy().astype(float)
            assert len(rt) == hb.trials
            assert sorted(rt[np.isfinite(rt)].tolist()) == sorted(hb.runtimes[hb.hits].tolist())
            agg = aggregate_running_time(
                sub, f_min=t, f_max=t, scale_f_log=False, eval_max=BUDGET,
                return_as_pandas=False,
            )  # fmt: skip
            assert agg.height == 1
            assert int(agg["success_count"][0]) == hb.successes
            if hb.successes:
                assert float(agg["ERT"][0]) == pytest.approx(hb.ert, rel=1e-9)
            checked += 1
    assert checked == 3 * len(FUNCTIONS) * len(NDIMS) * len(PRECISIONS)


def test_iohinspector_ecdf_equals_the_runtime_ecdf(exported):
    """``get_data_ecdf`` with bounds [t, next float above t] is the fraction of runs whose best
    so far is <= t at each budget: hillbench's runtime ECDF of that target."""
    import polars as pl
    from iohinspector.metrics import get_data_ecdf

    tmp, _, stats = exported
    data = _ioh_data(tmp)
    budgets = [1, 2, 5, 10, 20, 50, 100, BUDGET]
    compared = 0
    for (alg, fid, dim), sub in _groups(data, pl):
        p = 1.0
        hb = _hb(stats, alg, fid, dim, p)
        t = p + 1e-9
        cols = sub.select(["data_id", "algorithm_name", "evaluations", "raw_y"])  # mean() of all
        ecdf = get_data_ecdf(
            cols, f_min=t, f_max=float(np.nextafter(t, np.inf)), scale_f_log=False,
            eval_values=budgets, return_as_pandas=False,
        ).sort("evaluations")  # fmt: skip
        ours = runtime_ecdf([hb], normalise=False)
        expected = [np.searchsorted(ours.x, b, side="right") / ours.runs for b in budgets]
        assert ecdf["evaluations"].to_list() == budgets
        assert ecdf["eaf"].to_numpy() == pytest.approx(expected, abs=1e-12)
        compared += 1
    assert compared == 3 * len(FUNCTIONS) * len(NDIMS)


def _groups(data, pl):
    out = defaultdict(list)
    for key, sub in data.group_by(["algorithm_name", "function_id", "dimension"]):
        out[(key[0], int(key[1]), int(key[2]))] = sub
    assert len(out) == 3 * len(FUNCTIONS) * len(NDIMS)
    return sorted(out.items())


def test_other_heuristics_export_with_the_grid_minimum_as_f_opt(tmp_path, capsys):
    """Eq. 1 cells: numbered functions named after scenario and cell, F_opt = the "global"
    target; an ndiv sweep makes the algorithm names carry the cell; exact run lengths and
    their partial traces are left out with a note."""
    text = suite(
        "eq1",
        4,
        3,
        bowl("sweep", targets='[0.05, "global"]', budget=200, sweep='{ "space.ndiv" = [2, 3] }'),
        bowl(
            "exact",
            targets='["global"]',
            searchers='["grid-refinement"]',
            run_length='"exact"',
        ),
    )
    db = tmp_path / "r.sqlite"
    assert main(serial_run(write(tmp_path, text), db, "--quiet")) == 0
    capsys.readouterr()
    assert main(["export", "--db", str(db), "--format", "iohprofiler", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "left out 4 trial(s) with an exact run length" in err
    data = _ioh_data_of(tmp_path / "iohprofiler" / "eq1")
    assert sorted(set(data["algorithm_name"])) == ["random", "rrhc"]
    # one function per cell: the ndiv sweep gives two, numbered from 1 (no BBOB id in the suite)
    assert sorted(set(zip(data["function_id"], data["function_name"], strict=True))) == [
        (1, "sweep_space.ndiv=2"),
        (2, "sweep_space.ndiv=3"),
    ]
    assert data["raw_y"].min() == 0.0  # cost - F_opt with F_opt the grid minimum (Eq. 1: 0)
    with ResultsStore.open(db, create=False) as store:
        stats = {
            (s.searcher, s.cell_label): s
            for s in target_stats(store.load_latest())
            if s.target == "global"
        }
    from iohinspector.metrics import aggregate_running_time

    groups = data.group_by(["algorithm_name", "function_name", "dimension"])
    for (alg, fname, _), sub in groups:
        hb = stats[(alg, fname.removeprefix("sweep_"))]
        agg = aggregate_running_time(
            sub, f_min=1e-9, f_max=1e-9, scale_f_log=False, eval_max=200, return_as_pandas=False
        )
        assert int(agg["success_count"][0]) == hb.successes
        assert float(agg["ERT"][0]) == pytest.approx(hb.ert, rel=1e-9)


def test_bbob_cells_that_meet_as_one_problem_get_the_cell_in_the_algorithm_name(tmp_path):
    """A sweep of ndiv gives two cells with the same function and dimension: the COCO folders
    (and the algId cocopp reads) carry the cell, so no two cells share a file."""
    text = suite("nd", 2, 3, BBOB.replace('"space.ndim" = [2, 3]', '"space.ndiv" = [2, 3]'))
    db = tmp_path / "r.sqlite"
    assert main(serial_run(write(tmp_path, text), db, "--quiet")) == 0
    assert main(["export", "--db", str(db), "--format", "coco", "--out", str(tmp_path)]) == 0
    folders = sorted(p.name for p in (tmp_path / "coco" / "nd").iterdir())
    assert folders == sorted(
        f"{alg}_bbob_space.ndiv={n}"
        for alg in ("rrhc", "random", "grid-refinement")
        for n in (2, 3)
    )
    info = (tmp_path / "coco" / "nd" / "rrhc_bbob_space.ndiv=3" / "bbobexp_f8.info").read_text()
    assert "algId = 'rrhc bbob space.ndiv=3'" in info


def _ioh_data_of(folder):
    dm = iohinspector.DataManager()
    dm.add_folder(str(folder))
    return dm.load(monotonic=True, include_meta_data=True)
