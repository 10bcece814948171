"""What the climbers that compute ahead share (``lookahead``, harness/protocols.py).

A climber whose moves depend on costs alone computes, when the trial's costs are data (a
:class:`harness.engine.evaluation.CostOracle`), the rows it would ask stepping through ask/tell, and
returns many sweeps' rows per ask. :class:`Chunks` is the Python side every such climber
needs: chunks that grow (:data:`FIRST_CHUNK` doubling to :data:`MAX_CHUNK`) and stop at the
budget, restart points drawn a block ahead from the searcher's own generator in the stepwise
order, and the check that the costs told are the oracle's. The compiled side of each climber
is its own module (``_rrhc_kernel.py``). Row copies are shared here as inlined helpers; the
cost arithmetic is written out in each kernel's loop (the same code as helpers inlined by
numba ran at half the speed, measured).

Restart points: ``space.sample(rng, m)`` gives the same configurations as ``m`` calls of
``space.sample(rng, 1)`` and leaves the generator in the same state (numpy's bounded
integers draw 32-bit words one at a time from the bit generator, which buffers the other
half of a 64-bit draw itself). This is checked once per bit generator type and space shape
(:func:`block_draws_match`); where it does not hold the points are drawn one call each.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from harness import CostOracle
from harness.space import ControlSpace

#: rows in the first chunk an ``ask`` returns, doubled each ask up to :data:`MAX_CHUNK`: a
#: trial that ends early (a target reached) wastes little, a long one pays one round per
#: 16k cycles, and a chunk's rows, codes and costs stay in cache while the harness
#: accounts for them (65k rows measured slower, 4k no faster)
FIRST_CHUNK = 256
MAX_CHUNK = 1 << 14
#: restart points drawn at a time (doubled up to :data:`MAX_STARTS`)
FIRST_STARTS = 16
MAX_STARTS = 4096
#: slots of a kernel's integer state that :class:`Chunks` reads and writes
SPOS, NSTARTS, NOUT = 0, 1, 2


@functools.cache
def _matches(bitgen: type, ndim: int, ndiv: int) -> bool:
    space = ControlSpace(ndim, ndiv)
    try:
        one, block = (np.random.Generator(bitgen(20261217)) for _ in range(2))
    except Exception:  # a bit generator that cannot be seeded so: draw one at a time
        return False
    singles = np.concatenate([space.sample(one, 1) for _ in range(9)])
    together = space.sample(block, 9)
    after = one.integers(2**62) == block.integers(2**62)  # the same state after
    return bool(np.array_equal(singles, together) and after)


def block_draws_match(rng: np.random.Generator, space: ControlSpace) -> bool:
    """Whether ``space.sample(rng, m)`` is ``m`` calls of ``space.sample(rng, 1)`` (tested)."""
    return _matches(type(rng.bit_generator), space.ndim, space.ndiv)


def full_fits(space: ControlSpace) -> bool:
    """Whether the full neighbourhood can be enumerated; where it cannot, a climber stays
    stepwise, so its ask fails exactly as it always did."""
    try:
        space.full_neighbours(np.zeros(space.ndim, dtype=np.int64))
    except ValueError:
        return False
    return True


def draw_starts(rng: np.random.Generator, space: ControlSpace, m: int) -> np.ndarray:
    """The next ``m`` restart points, as ``m`` calls of ``space.sample(rng, 1)`` would draw."""
    if block_draws_match(rng, space):
        return space.sample(rng, m)
    return np.concatenate([space.sample(rng, 1) for _ in range(m)])


class Chunks:
    """Chunks of rows for one trial, restart points a block ahead, the tell-time check.

    ``ist`` is the kernel's integer state; slots :data:`SPOS` (restart points used),
    :data:`NSTARTS` (points in the block) and :data:`NOUT` (rows written) are read here.
    """

    def __init__(
        self,
        space: ControlSpace,
        rng: np.random.Generator,
        oracle: CostOracle,
        budget: int,
        max_batch: int,
        n_state: int,
    ) -> None:
        self.space, self.rng, self.oracle = space, rng, oracle
        self.left = int(budget)  # cycles the harness will still count at most
        self.max_batch = max_batch  # the most rows one round of the climber asks
        self.ist = np.zeros(n_state, dtype=np.int64)
        self.starts = np.empty((0, space.ndim), dtype=np.int64)
        self.block_state: dict | None = None  # the generator before the current block
        self.n_block = FIRST_STARTS
        self.chunk = FIRST_CHUNK
        self.last_costs: np.ndarray | None = None
        ndim, npd = space.ndim, space.n_per_dim
        # flat-code strides where the space has them (tables and remembered points need them)
        self.strides = np.array(
            [npd ** (ndim - 1 - j) if space.flat_fits else 0 for j in range(ndim)], dtype=np.int64
        )
        self.prefix = np.empty(ndim, dtype=np.float64)  # scratch: partial sums of a point

    def new_chunk(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(rows, costs, want)``: fresh buffers for the next chunk of ``want`` rows (and up
        to one round more: a chunk ends on a whole round)."""
        want = max(1, min(self.chunk, self.left))
        self.chunk = min(2 * self.chunk, MAX_CHUNK)
        rows = np.empty((want + self.max_batch, self.space.ndim), dtype=np.int64)
        self.ist[NOUT] = 0
        return rows, np.empty(len(rows), dtype=np.float64), want

    def chunk_done(self, rows: np.ndarray, costs: np.ndarray) -> np.ndarray:
        n = int(self.ist[NOUT])
        self.left -= n
        self.last_costs = costs[:n]
        return rows[:n]

    def check(self, costs: np.ndarray) -> None:
        """The costs the harness told for the last chunk must be the oracle's (to the bit)."""
        if self.last_costs is None or not np.array_equal(costs, self.last_costs):
            raise ValueError(
                "the costs told differ from the costs lookahead computed from the oracle; "
                "the harness must cost batches exactly as its CostOracle does"
            )

    def draw_block(self) -> None:
        """The next block of restart points (the generator's state before it kept)."""
        self.block_state = self.rng.bit_generator.state
        self.starts = draw_starts(self.rng, self.space, self.n_block)
        self.n_block = min(2 * self.n_block, MAX_STARTS)
        self.ist[SPOS], self.ist[NSTARTS] = 0, len(self.starts)

    def rewind(self) -> None:
        """Put the generator where stepping would have left it: at the block's start, then
        the block's points used drawn again; the rest of the block is dropped."""
        if self.block_state is not None:
            self.rng.bit_generator.state = self.block_state
            used = int(self.ist[SPOS])
            if used:
                draw_starts(self.rng, self.space, used)
        self.starts = np.empty((0, self.space.ndim), dtype=np.int64)
        self.ist[SPOS], self.ist[NSTARTS] = 0, 0


class ComputedAhead:
    """A stepped searcher's ``ask`` and ``tell`` through the chunks its ``lookahead`` computed
    (``self._ahead``) once it has, else its own (put it first among the bases)."""

    _ahead: Chunks | None = None

    def ask(self) -> np.ndarray:
        if self._ahead is not None:
            return self._ahead.ask()
        return super().ask()  # type: ignore[misc]

    def tell(self, batch: np.ndarray, costs: np.ndarray) -> None:
        if self._ahead is not None:
            self._ahead.check(costs)
            return
        super().tell(batch, costs)  # type: ignore[misc]


# --------------------------------------------------------------------------- compiled


@numba.njit(inline="always")
def put_row(src, rows, i):  # pragma: no cover - compiled
    for j in range(src.shape[0]):
        rows[i, j] = src[j]


@numba.njit(inline="always")
def get_row(rows, i, dst):  # pragma: no cover - compiled
    for j in range(dst.shape[0]):
        dst[j] = rows[i, j]
