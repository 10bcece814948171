"""Model-predictive path integral control (MPPI) on the grid: the field's sampling planner.

MPPI (Williams et al., "Information theoretic MPC for model-based reinforcement learning",
ICRA 2017; reference implementation pytorch_mppi, ``MPPI._compute_weighting`` and
``shift_nominal_trajectory``) keeps a nominal control sequence, samples noisy copies of it,
and moves the nominal to their cost-weighted mean. On hillbench's grid:

1. draw ``samples`` perturbations of the nominal: normal noise of standard deviation
   ``sigma`` **in control units** (rad/m for the robot), added to the nominal's control and
   snapped to the nearest grid value (clipped to the bounds); every sample is a counted cycle;
2. weight them by ``exp(-(cost - min cost) / temperature)`` (pytorch_mppi's weighting: the
   best sample has weight 1 before normalising, so the weights never underflow all at once);
3. move the nominal to the weighted mean of the samples' controls, snapped to the grid;
   repeat.

Why ``sigma`` in control units rather than grid steps: MPPI's noise is a property of the
control (how far a plan may wander from the nominal), so the same sigma explores the same
physical neighbourhood at coarse and fine control; in grid steps it would explore 4x wider
at ndiv 3 than at ndiv 5. The default, 0.6 rad/m, is 1/7 of the robot's range (-2.1..2.1):
about one step of the coarse grid (0.525), four of the fine one.

Noise annealing (optional, off by default): with ``sigma_decay`` d < 1 the noise of
iteration i is ``max(sigma * d**i, sigma_min)``, so the samples spread wide while the nominal
travels and gather round it as it settles (what cross-entropy's law does by itself). The
schedule restarts with every search (every closed-loop step). Without it (d = 1) the draws
are those of the code before the option existed, to the bit (tests/builtins/test_mppi.py).
Set ``sigma_min``: at zero noise every sample snaps to the nominal, and the cycles are spent
re-evaluating it. On the bowl of tests/builtins/test_mppi.py (ndim 4, ndiv 5, 40 seeds) the
median cycles to the first sample on the minimum at sigma 0.6 fall from 11,692 to 300 with
``sigma_decay = 0.85, sigma_min = 0.1`` (cross-entropy: 227).

What it does not do that pytorch_mppi does: no control cost (``lambda * u' Sigma^-1 eps``:
Eq. 3 has no control term, and the grid bounds the controls already); the nominal moves to
the weighted mean of the snapped samples (pytorch_mppi adds the weighted noise to a
continuous nominal; on a grid the two differ by the snapping only). The harness keeps the
best configuration seen (every searcher's answer is its best sample, and the closed loop
drives it); MPPI's own answer would be the nominal.

Warm start: ``warm(plan)`` (closed loop) makes the shifted previous plan the first nominal:
MPPI's receding-horizon shift (pytorch_mppi rolls the sequence left and fills the end with
``u_init``; hillbench's shift repeats the last entry, see harness/engine/drive.py). Without
it the first nominal is the centre of the grid (straight ahead for the robot: pytorch_mppi's
zero ``u_init``) or, with ``init = "random"``, a uniformly random configuration.
"""

from __future__ import annotations

import numpy as np

from harness import hookimpl
from harness.stepper import Search, SteppedSearcher, positive_float, positive_int

INITS = ("centre", "random")


class MPPI(SteppedSearcher):
    """MPPI: sample around a nominal plan, move it to the cost-weighted mean, repeat.

    Options:
      samples: perturbations per iteration (= per ask; default 32).
      sigma: noise standard deviation in control units (default 0.6; rad/m for the robot).
      temperature: the weighting's temperature in cost units (default 0.05; Eq. 3's costs
        are metres of travel left: a sample 0.05 worse than the best weighs 1/e of it).
      sigma_decay: the noise's factor per iteration, in (0, 1] (default 1: no annealing).
      sigma_min: the annealed noise's floor in control units (default 0), at most sigma.
      init: the first nominal without a warm start, "centre" (default) or "random".
      warm_start: true (default) starts from ``warm(plan)``'s plan in a closed loop.

    Events: ``nominal`` when the nominal moves (src, dst; it has no cost: MPPI never
    evaluates the nominal itself, only its samples).
    """

    def __init__(
        self,
        space,
        rng,
        *,
        samples: int = 32,
        sigma: float = 0.6,
        temperature: float = 0.05,
        sigma_decay: float = 1.0,
        sigma_min: float = 0.0,
        init: str = "centre",
        warm_start: bool = True,
    ) -> None:
        super().__init__(space, rng)
        self.samples = positive_int("samples", samples)
        self.sigma = positive_float("sigma", sigma)
        self.temperature = positive_float("temperature", temperature)
        self.sigma_decay = positive_float("sigma_decay", sigma_decay, upper=1.0)
        number = isinstance(sigma_min, int | float) and not isinstance(sigma_min, bool)
        if not (number and 0.0 <= sigma_min <= self.sigma):
            raise ValueError(
                f"sigma_min must be a number in [0, sigma = {self.sigma:g}], got {sigma_min!r}"
            )
        self.sigma_min = float(sigma_min)
        if init not in INITS:
            raise ValueError(f"init must be one of {', '.join(INITS)}, got {init!r}")
        if not isinstance(warm_start, bool):
            raise ValueError(f"warm_start must be true or false, got {warm_start!r}")
        self.init = init
        self.warm_start = warm_start
        self._warm: np.ndarray | None = None
        low = np.broadcast_to(np.asarray(space.low, dtype=np.float64), (space.ndim,))
        high = np.broadcast_to(np.asarray(space.high, dtype=np.float64), (space.ndim,))
        self._step = (high - low) / max(space.max_index, 1)
        self.sigma_steps = self.sigma / self._step  # the noise in grid steps, per dimension

    def sigma_at(self, iteration: int) -> float:
        """The noise (control units) of an iteration of one search (0: the first)."""
        return max(self.sigma * self.sigma_decay**iteration, self.sigma_min)

    def warm(self, plan: np.ndarray) -> None:
        """The closed loop's shifted previous plan: the first nominal (``warm_start``)."""
        if self.warm_start:
            self._warm = np.asarray(plan, dtype=np.int64).reshape(self.space.ndim).copy()

    def _first(self) -> np.ndarray:
        if self._warm is not None:
            return self._warm
        if self.init == "random":
            return self.random_start()
        return np.full(self.space.ndim, self.space.max_index // 2, dtype=np.int64)

    def search(self) -> Search:
        rng, top, ndim = self.rng, self.space.max_index, self.space.ndim
        nominal = self._first()
        iteration = 0
        while True:
            spread = self.sigma_at(iteration) / self._step  # sigma_steps without annealing
            iteration += 1
            noise = rng.normal(0.0, spread, size=(self.samples, ndim))
            batch = np.clip(np.rint(nominal + noise), 0, top).astype(np.int64)
            costs = yield batch
            weights = mppi_weights(costs, self.temperature)
            mean = weights @ batch.astype(np.float64)
            new = np.clip(np.rint(mean), 0, top).astype(np.int64)
            if not np.array_equal(new, nominal):  # the nominal itself is not evaluated
                self.emit("nominal", src=nominal.tolist(), dst=new.tolist())
            nominal = new


def mppi_weights(costs: np.ndarray, temperature: float) -> np.ndarray:
    """Normalised MPPI weights ``exp(-(cost - min) / temperature)`` (sum 1). Infinite costs
    weigh 0; if every cost is infinite, all weigh alike."""
    costs = np.asarray(costs, dtype=np.float64)
    finite = np.isfinite(costs)
    if not finite.any():
        return np.full(len(costs), 1.0 / len(costs))
    w = np.zeros(len(costs))
    w[finite] = np.exp(-(costs[finite] - costs[finite].min()) / temperature)
    return w / w.sum()


@hookimpl
def register_searchers(register):
    register("mppi", MPPI)
