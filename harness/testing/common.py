"""What every check shares: the default spaces, landscapes and budgets, the landscapes
searchers are driven on, and the bounded, labelled call into a plugin."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from harness.engine.alarm import alarm
from harness.errors import raised_at
from harness.protocols import Rollout
from harness.space import ControlSpace

#: The spaces searchers are driven on by default: tiny, so exhaustion is reachable, and
#: covering ndiv 0 (two values per dimension), one dimension and several.
SMALL_SPACES: tuple[dict[str, Any], ...] = (
    {"ndim": 1, "ndiv": 2},
    {"ndim": 2, "ndiv": 0},
    {"ndim": 2, "ndiv": 2},
    {"ndim": 3, "ndiv": 1},
    {"ndim": 2, "ndiv": 3, "low": -2.1, "high": 2.1},
)
LANDSCAPES = ("random", "bowl", "plateau")
DEFAULT_CYCLES = 300
HARNESS_BUDGETS = (1, 7, 60)
TIMEOUT_S = 20.0


class ContractSkipped(Exception):
    """The plugin cannot be checked here (an optional dependency is missing)."""


# --------------------------------------------------------------------------- helpers


def _label(kind: str, name: str, options: dict | None) -> str:
    opts = f" {json.dumps(options, sort_keys=True, default=str)}" if options else ""
    return f"{kind} {name!r}{opts}"


def _space_label(space: ControlSpace) -> str:
    return f"space ndim={space.ndim} ndiv={space.ndiv} ({space.n_config} configurations)"


def _fail(where: str, message: str) -> AssertionError:
    return AssertionError(f"{where}: {message}")


def _jsonable(value: Any, what: str, where: str) -> None:
    try:
        json.dumps(value, allow_nan=True)
    except (TypeError, ValueError) as err:
        raise _fail(
            where,
            f"{what} is not JSON-able ({err}); use plain int/float/str/list/dict "
            f"(e.g. array.tolist(), float(x))",
        ) from None


def _deadline(seconds: float, where: str, call: str):
    """Fail a call that does not return in time (on the main thread of POSIX systems)."""
    message = f"{call} did not return within {seconds:g} s (an endless loop?)"
    return alarm(seconds, lambda: _fail(where, message))


def _call(where: str, what: str, fn: Callable, *args, **kwargs):
    """Call plugin code; anything it raises becomes a failure naming the call."""
    try:
        with _deadline(TIMEOUT_S, where, what):
            return fn(*args, **kwargs)
    except AssertionError:
        raise
    except Exception as err:
        raise _fail(
            where, f"{what} raised {type(err).__name__}: {err} (at {raised_at(err)})"
        ) from err


# --------------------------------------------------------------------------- landscapes


class Landscape:
    """A deterministic cost over grid indices, used to drive searchers without a simulator."""

    def __init__(self, space: ControlSpace, kind: str, seed: int = 0) -> None:
        if kind not in LANDSCAPES:
            raise ValueError(f"landscape must be one of {LANDSCAPES}, got {kind!r}")
        self.space, self.kind = space, kind
        rng = np.random.default_rng([seed, LANDSCAPES.index(kind), space.ndim, space.ndiv])
        self.centre = space.sample(rng, 1)[0]
        self.table = rng.random(space.n_config) if kind == "random" else None

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        batch = np.asarray(batch, dtype=np.int64)
        if self.kind == "random":
            return self.table[self.space.flat(batch)]
        if self.kind == "bowl":
            return np.sum((batch - self.centre) ** 2, axis=-1).astype(np.float64)
        return np.zeros(len(batch))


class ContractLandscape:
    """Contract landscape: the kit's deterministic cost, read back from the controls.

    Options: landscape ("random", "bowl" or "plateau"). It counts the rows it scores, so
    the kit can compare evaluations with the cycles the trial loop reports.
    """

    def __init__(self, space, rng, world=None, *, landscape: str = "random") -> None:
        self.space = space
        self.landscape = Landscape(space, landscape, int(rng.integers(2**31)))
        self.evaluated = 0
        step = space.values(np.ones(space.ndim)) - space.values(np.zeros(space.ndim))
        self._lo, self._step = space.values(np.zeros(space.ndim)), step

    def cost(self, rollout: Rollout) -> np.ndarray:
        idx = np.rint((np.asarray(rollout.controls) - self._lo) / self._step).astype(np.int64)
        self.evaluated += len(idx)
        return self.landscape(idx)


class ContractIdentity:
    """Contract identity simulator: the rollout is the control itself."""

    def __init__(self, space, world=None) -> None:
        self.space = space

    def rollout(self, controls: np.ndarray) -> Rollout:
        return Rollout(controls=np.asarray(controls))


# --------------------------------------------------------------------------- searchers
