"""COCO's 24 noiseless BBOB functions (cocoex) as heuristics on the grid's control values."""

from __future__ import annotations

import numpy as np

from harness import hookimpl

INSTALL_HINT = "the bbob heuristic needs coco-experiment: pip install 'hillbench[bbob]'"
#: BBOB's function ids and the box its optima lie in (x_opt in [-4, 4]^n, searched in [-5, 5]^n)
FUNCTIONS = range(1, 25)
DOMAIN = (-5.0, 5.0)
#: drawn instance ids are uniform in 1 .. INSTANCES (COCO builds any positive instance id)
INSTANCES = 10_000
#: the five groups of COCO's documentation, by function id
GROUPS = {
    "separable": range(1, 6),
    "moderate": range(6, 10),
    "ill-conditioned": range(10, 15),
    "multimodal": range(15, 20),
    "weakly structured": range(20, 25),
}


def _cocoex():
    try:
        import cocoex
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return cocoex


def group_of(function: int) -> str:
    """The BBOB function group of a function id (``"separable"`` ... ``"weakly structured"``)."""
    return next(name for name, ids in GROUPS.items() if function in ids)


class Bbob:
    """COCO's BBOB function 1-24 (cocoex) at the controls; the COCO instance drawn per trial.

    Options:
      function: the BBOB function id, 1 to 24 (required).
      instance: a COCO instance id (every trial meets that one), or "drawn" (default): each
        trial's instance id is drawn uniformly from 1 to 10,000 by the trial's heuristic
        stream, so every searcher of a trial meets the same instance.

    The cost is the function's value f(x) at the physical controls x (pair with simulator
    ``identity``); BBOB's domain is [-5, 5] in every dimension, so give the space
    ``low = -5.0, high = 5.0``. ``optimum()`` is the continuous optimum f_opt, which targets
    ``{ precision = p }`` (reached at a cost <= f_opt + p) are measured from; the grid's own
    minimum is not known without a table, so ``"global"`` tabulates the space
    (``evaluation = "auto"``) and needs ``n_config <= table_limit``. A batch is evaluated in one
    call of cocoex's vectorised ``BareProblem`` (no Python loop per row).
    """

    contract = {"options": {"function": 15}, "space": {"ndim": 3, "ndiv": 3, "low": -5, "high": 5}}

    def __init__(
        self, space, rng, world=None, *, function: int, instance: int | str = "drawn"
    ) -> None:
        if isinstance(function, bool) or not isinstance(function, int) or function not in FUNCTIONS:
            raise ValueError(f"function must be a BBOB function id 1..24, got {function!r}")
        if instance == "drawn":
            instance = int(rng.integers(1, INSTANCES + 1))
        elif isinstance(instance, bool) or not isinstance(instance, int) or instance < 1:
            raise ValueError(
                f'instance must be "drawn" or a COCO instance id >= 1, got {instance!r}'
            )
        if space.ndim < 2:
            raise ValueError(
                f"BBOB functions are defined from ndim = 2 on, got ndim = {space.ndim}"
            )
        self.function = function
        self.coco_instance = instance
        self.ndim = space.ndim
        self._problem = _cocoex().BareProblem("bbob", function, space.ndim, instance)
        self._f_opt = float(self._problem.best_value())

    def cost(self, rollout) -> np.ndarray:
        x = np.ascontiguousarray(rollout.controls, dtype=np.float64)
        if len(x) == 0:
            return np.zeros(0)
        return np.asarray(self._problem(x), dtype=np.float64).reshape(len(x))

    def optimum(self) -> float:
        """f_opt: the function's minimum over the continuous box (not the grid's)."""
        return self._f_opt

    def instance(self) -> dict:
        return {
            "suite": "bbob",
            "function": self.function,
            "coco_instance": self.coco_instance,
            "f_opt": self._f_opt,
        }


@hookimpl
def register_heuristics(register):
    register("bbob", Bbob)
