"""IOHexperimenter's continuous problems (ioh) as heuristics: what cocoex lacks, CEC 2013 / 2022.

ioh's ``ProblemClass.REAL`` holds BBOB's 24 functions (the same values as cocoex: ids 1-24),
the star-discrepancy problems (30-59), CEC 2022's twelve (1001-1012) and CEC 2013's twenty
niching functions (1101-1120).
"""

from __future__ import annotations

import math

import numpy as np

from harness import hookimpl

INSTALL_HINT = "the ioh heuristic needs ioh: pip install 'hillbench[ioh]'"
#: drawn instance ids are uniform in 1 .. INSTANCES
INSTANCES = 10_000


def _ioh():
    try:
        import ioh
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return ioh


class IohProblem:
    """An ioh continuous problem (CEC 2022, CEC 2013, star discrepancy, BBOB) at the controls.

    Options:
      problem: ioh's problem id in ``ProblemClass.REAL`` (1001-1012 CEC 2022, 1101-1120 CEC
        2013, 30-59 star discrepancy, 1-24 BBOB) or its name (``"CEC2022Zakharov"``); required.
      instance: an ioh instance id, or "drawn" (default): drawn per trial from 1 to 10,000 by
        the trial's heuristic stream, shared by every searcher of the trial.

    The cost is the problem's value at the physical controls (pair with simulator
    ``identity``), negated for ioh's maximisation problems so that lower is better. Give the
    space the problem's box (CEC: ``low = -100.0, high = 100.0``; CEC 2013 varies per function;
    ``hillbench plugins`` does not know it). ``optimum()`` is ioh's optimum value (negated for
    maximisation), None where ioh does not know it (star discrepancy). ioh evaluates a list of
    rows in one call; there is no numpy path (benchmarks/bench_bbob.py measures it).
    """

    contract = {
        "options": {"problem": 1004},
        "space": {"ndim": 2, "ndiv": 3, "low": -100.0, "high": 100.0},
    }

    def __init__(
        self, space, rng, world=None, *, problem: int | str, instance: int | str = "drawn"
    ) -> None:
        ioh = _ioh()
        names = ioh.ProblemClass.REAL.problems
        if isinstance(problem, str):
            ids = {v: k for k, v in names.items()}
            if problem not in ids:
                raise ValueError(f"problem {problem!r} is not one of ioh's REAL problems")
            problem = ids[problem]
        if isinstance(problem, bool) or not isinstance(problem, int) or problem not in names:
            raise ValueError(
                f"problem must be an id of ioh.ProblemClass.REAL (1001-1012 CEC 2022, "
                f"1101-1120 CEC 2013, 30-59 star discrepancy, 1-24 BBOB), got {problem!r}"
            )
        if instance == "drawn":
            instance = int(rng.integers(1, INSTANCES + 1))
        elif isinstance(instance, bool) or not isinstance(instance, int) or instance < 1:
            raise ValueError(
                f'instance must be "drawn" or an ioh instance id >= 1, got {instance!r}'
            )
        self.problem_id = problem
        self.ioh_instance = instance
        self._f = ioh.get_problem(problem, instance, space.ndim, ioh.ProblemClass.REAL)
        self._sign = -1.0 if self._f.meta_data.optimization_type.name == "MAX" else 1.0
        y = self._sign * float(self._f.optimum.y)
        self._optimum = y if math.isfinite(y) else None

    def cost(self, rollout) -> np.ndarray:
        x = np.asarray(rollout.controls, dtype=np.float64)
        if len(x) == 0:
            return np.zeros(0)
        return self._sign * np.asarray(self._f(x.tolist()), dtype=np.float64)

    def optimum(self) -> float | None:
        """ioh's optimum value (lower is better here), or None where ioh does not know it."""
        return self._optimum

    def instance(self) -> dict:
        out = {
            "suite": "ioh",
            "problem": self.problem_id,
            "name": self._f.meta_data.name,
            "ioh_instance": self.ioh_instance,
        }
        if self._optimum is not None:
            out["f_opt"] = self._optimum
        return out


@hookimpl
def register_heuristics(register):
    register("ioh", IohProblem)
