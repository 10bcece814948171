"""Robot evaluator speed and accuracy, side by side in one run.

    python benchmarks/bench_rollouts.py [--preset wide|thin] [--seed N] [--seconds S]

Prints, for one Perlin corridor and the paper's fine space (ndim 4, ndiv 5, ±2.1 rad/m):
  * rollouts per second (diff-drive rollout + path-clearance cost) at batch sizes 1, 8, 1024
    and 100000, for the evaluator the harness uses and for a naive reference written here
    (one configuration at a time, closed-form arcs in numpy, exact shapely distance per
    sample point), and the largest cost difference between the two;
  * the time to tabulate the fine 33**4 space (distance field build shown separately);
  * the distance field's error against shapely on random points near the walls.
Aims (issue 3): >= 400000 rollouts/s at batch 1024 on one core; the fine table in < 3 s;
max distance error < 1 mm. numba runs single-threaded here (no parallel loops), so every
number is one core.

Then, with the ``mujoco`` extra installed, the MuJoCo robot (``mujoco-drive``, issue 21)
beside ``diff-drive`` on the same corridor: rollouts per second at batch 1024 for the 1.2 m
look-ahead (ndim 4 x 0.3 m; 60 physics steps of 20 ms, one thread), without and with the
Eq. 3 cost, and, side by side, what bounds it: the same robot at 10 ms steps (120), the bare
``mujoco.rollout`` call without the wrapper's path building, and MuJoCo's floor on this
machine (one free body, no contacts, no actuators, the same 60 steps); then the wall-clock
rate with ``nthread`` = cores (a ``mujoco.rollout.Rollout`` pool: one process, every core);
the coarse table (ndiv 3, 6561 plans) by chunked direct evaluation; and a straight and
constant-curvature plans against the exact arc, the end-point error at 1.2 m
(tests/builtins/test_mujoco_drive.py holds these to bounds). Aim: >= 5000 MuJoCo rollouts
per CPU-second. ``--mujoco-only`` skips the first part.
"""

from __future__ import annotations

import argparse
import io
import time

import numpy as np
import shapely

from harness import ControlSpace
from plugins.heuristics.path_clearance import PathClearance
from plugins.simulators.diff_drive import DiffDrive
from plugins.worlds.perlin_corridor import PerlinCorridor


def naive_costs(world, controls: np.ndarray, seg: float = 0.3, spacing: float = 0.005):
    """One configuration at a time, exact shapely distances: the slow, obvious reference."""
    out = np.empty(len(controls))
    steps = int(np.ceil(seg / spacing - 1e-9))
    s = np.linspace(0.0, seg, steps + 1)[1:]
    for r, ks in enumerate(controls):
        x, y, th = world.start
        pts, travel = [(x, y)], [0.0]
        for j, k in enumerate(ks):
            if k == 0.0:
                px, py = x + s * np.cos(th), y + s * np.sin(th)
            else:
                px = x + (np.sin(th + k * s) - np.sin(th)) / k
                py = y - (np.cos(th + k * s) - np.cos(th)) / k
            pts += list(zip(px, py, strict=True))
            travel += list(j * seg + s)
            x, y, th = px[-1], py[-1], th + k * seg
        d = shapely.distance(world.walls, shapely.points(np.array(pts)))
        dmin = np.maximum(np.minimum.accumulate(d), 1e-4)
        out[r] = np.min((len(ks) * seg - np.array(travel)) + 0.1 * (0.01 / dmin) ** 2)
    return out


def rate(fn, batch: np.ndarray, seconds: float, clock=time.perf_counter) -> float:
    """Rows per second of ``fn(batch)`` over at least ``seconds`` of ``clock``."""
    fn(batch[:1])  # warm (compiled kernels, caches)
    n, t0 = 0, clock()
    while True:
        fn(batch)
        n += len(batch)
        dt = clock() - t0
        if dt >= seconds:
            return n / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="wide", choices=["wide", "thin"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--mujoco-only", action="store_true", help="only the MuJoCo robot")
    args = ap.parse_args()
    if args.mujoco_only:
        mujoco_section(args)
        return

    space = ControlSpace(4, 5, -2.1, 2.1)
    t0 = time.perf_counter()
    world = PerlinCorridor(np.random.default_rng(args.seed), preset=args.preset)
    t_world = time.perf_counter() - t0
    t0 = time.perf_counter()
    world.field  # noqa: B018
    t_field = time.perf_counter() - t0
    sim = DiffDrive(space, world)
    heur = PathClearance(space, None, world)
    print(
        f"corridor: preset {args.preset}, seed {args.seed}; {sim.n_points} points per path "
        f"({sim.spacing * 1000:.1f} mm apart); field {world.field.values.shape} at "
        f"{world.field.res * 1000:.2f} mm"
    )
    print(f"world geometry {t_world * 1000:.0f} ms, distance field {t_field * 1000:.0f} ms\n")

    def fast(batch):
        return heur.cost(sim.rollout(space.values(batch)))

    def naive(batch):
        return naive_costs(world, space.values(batch))

    rng = np.random.default_rng(1)
    print(f"{'batch':>8} {'evaluator/s':>14} {'naive/s':>10} {'ratio':>8}")
    naive_rate = None
    for b in (1, 8, 1024, 100000):
        batch = space.sample(rng, b)
        r_fast = rate(fast, batch, args.seconds)
        if naive_rate is None or b <= 8:  # it is one configuration at a time: same at any b
            naive_rate = rate(naive, batch[: min(b, 64)], args.seconds)
        print(f"{b:>8} {r_fast:>14,.0f} {naive_rate:>10,.0f} {r_fast / naive_rate:>7,.0f}x")
    sample = space.sample(rng, 300)
    diff = np.abs(fast(sample) - naive(sample))
    print(
        f"cost difference evaluator vs naive on 300 configurations: max {diff.max():.2e}, "
        f"median {np.median(diff):.2e} (from the field's sub-mm distance error)\n"
    )

    # tabulation of the whole fine space: the fast path, then the generic chunked route
    t0 = time.perf_counter()
    table = heur.tabulate(space, sim)
    t_tab = time.perf_counter() - t0
    idx = space.sample(rng, 5000)
    same = np.array_equal(table[space.flat(idx)], fast(idx))
    print(
        f"fine table ({space.n_config:,} configurations): {t_tab:.3f} s "
        f"(+ {t_field:.2f} s distance field when not cached; "
        f"{space.n_config / t_tab:,.0f} configurations/s); "
        f"lookups == direct on 5000: {same}"
    )
    chunk = 1 << 15
    t0 = time.perf_counter()
    for lo in range(0, 8 * chunk, chunk):
        fast(space.unflat(np.arange(lo, lo + chunk)))
    t_chunk = (time.perf_counter() - t0) / (8 * chunk) * space.n_config
    print(
        f"the same by chunked direct evaluation (no prefix sharing): ~{t_chunk:.1f} s "
        f"(extrapolated from {8 * chunk:,})"
    )
    print(f"minimum {table.min():.6f}, K = {int(np.sum(table <= table.min() + 1e-9))}")
    t0 = time.perf_counter()
    np.save(io.BytesIO(), table)
    print(
        f"(a cached table is one {table.nbytes / 1e6:.1f} MB .npy file; serialising it "
        f"takes {time.perf_counter() - t0:.3f} s)\n"
    )

    # distance error against shapely
    x0, y0, x1, y1 = world.bounds
    pts = rng.uniform([x0, y0], [x1, y1], size=(100000, 2))
    exact = world.exact_distance(pts)
    for lo, hi, label in (
        (0, 0.01, "within 1 cm of a wall"),
        (0, 0.05, "within 5 cm"),
        (0, np.inf, "anywhere in the corridor"),
    ):
        sel = (exact > lo) & (exact < hi)
        err = world.distance(pts[sel]) - exact[sel]
        print(
            f"distance error vs shapely, {label:<26} n={sel.sum():>6}: max |e| "
            f"{np.abs(err).max() * 1000:.3f} mm, mean |e| {np.abs(err).mean() * 1000:.3f} mm"
        )
    walls = exact == 0
    print(
        f"inside the walls (n={walls.sum()}): max field value "
        f"{world.distance(pts[walls]).max() * 1000:.3f} mm (0 = collision)"
    )
    mujoco_section(args)


def mujoco_section(args) -> None:
    """mujoco-drive beside diff-drive: rollout rate, coarse table, distance from the arcs."""
    try:
        from plugins.simulators.mujoco_drive import MujocoDrive
    except ImportError as err:  # pragma: no cover - the module imports mujoco lazily
        print(f"\nmujoco-drive: skipped ({err})")
        return
    try:
        import mujoco
    except ImportError:
        print("\nmujoco-drive: skipped (pip install 'hillbench[mujoco]')")
        return
    import os

    coarse = ControlSpace(4, 3, -2.1, 2.1)
    world = PerlinCorridor(np.random.default_rng(args.seed), preset=args.preset)
    mj, dd = MujocoDrive(coarse, world), DiffDrive(coarse, world)
    heur = PathClearance(coarse, None, world)
    print(
        f"\nmujoco-drive (MuJoCo {mujoco.__version__}): {mj.steps} physics steps of "
        f"{mj.timestep * 1000:.0f} ms per 0.3 m segment, {mj.n_points} points per path; "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    rng = np.random.default_rng(2)
    batch = coarse.values(coarse.sample(rng, 1024))
    mj10 = MujocoDrive(coarse, world, timestep=0.01)
    wheels = np.ascontiguousarray(np.repeat(mj.wheel_speeds(batch), mj.steps, axis=1))
    init = mj._state[None, :]
    bare = mujoco.MjModel.from_xml_string(
        '<mujoco><option gravity="0 0 0" timestep="0.02"/><worldbody><body><freejoint/>'
        '<geom type="sphere" size="0.05" contype="0" conaffinity="0"/></body></worldbody>'
        "</mujoco>"
    )
    bare_data = mujoco.MjData(bare)
    bare_init = np.zeros((1, mujoco.mj_stateSize(bare, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(bare, bare_data, bare_init[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    bare_ctrl = np.zeros((1, mj.steps * coarse.ndim, 0))

    def bare_rollout(c):
        return mujoco.rollout.rollout(bare, bare_data, np.repeat(bare_init, len(c), axis=0),
                                      bare_ctrl)  # fmt: skip

    rows = [
        ("diff-drive rollout", lambda c: dd.rollout(c)),
        ("mujoco-drive rollout", lambda c: mj.rollout(c)),
        ("diff-drive rollout + Eq. 3", lambda c: heur.cost(dd.rollout(c))),
        ("mujoco-drive rollout + Eq. 3", lambda c: heur.cost(mj.rollout(c))),
        ("  the same at 10 ms steps", lambda c: mj10.rollout(c)),
        ("  bare mujoco.rollout call", lambda c: mujoco.rollout.rollout(
            mj.model, mj._data, init, wheels[: len(c)])),
        ("  floor: free body, 60 steps", bare_rollout),
    ]  # fmt: skip
    # wall time, and this process's CPU time: under load the second is the one-core rate
    rates = {name: rate(fn, batch, args.seconds) for name, fn in rows}
    cpu = {name: rate(fn, batch, args.seconds, time.process_time) for name, fn in rows}
    base = rates["mujoco-drive rollout"]
    print(
        f"{'batch 1024, 1.2 m look-ahead':<30} {'rollouts/s':>12} {'vs mujoco':>10} "
        f"{'per CPU-second':>15}"
    )
    for name, r in rates.items():
        print(f"{name:<30} {r:>12,.0f} {r / base:>9,.1f}x {cpu[name]:>15,.0f}")
    nthread = os.cpu_count() or 1
    pool = mujoco.rollout.Rollout(nthread=nthread)
    datas = [mujoco.MjData(mj.model) for _ in range(nthread)]
    try:
        r_pool = rate(lambda c: pool.rollout(mj.model, datas, init, wheels[: len(c)]), batch,
                      args.seconds)  # fmt: skip
    finally:
        pool.close()
    print(
        f"bare mujoco.rollout, nthread {nthread}: {r_pool:,.0f} rollouts/s wall "
        f"({r_pool / rates['  bare mujoco.rollout call']:.2f}x one thread's wall rate; "
        f"load average {os.getloadavg()[0]:.1f})"
    )
    every = coarse.unflat(np.arange(coarse.n_config))
    t0 = time.perf_counter()
    table = heur.cost(mj.rollout(coarse.values(every)))
    t_mj = time.perf_counter() - t0
    t0 = time.perf_counter()
    exact = heur.tabulate(coarse, dd)
    t_dd = time.perf_counter() - t0
    print(
        f"coarse table ({coarse.n_config} plans): mujoco-drive {t_mj:.2f} s, diff-drive "
        f"{t_dd * 1000:.1f} ms (fast path); same argmin: "
        f"{int(np.argmin(table)) == int(np.argmin(exact))}, minima {table.min():.4f} vs "
        f"{exact.min():.4f}"
    )
    print(f"{'plan':<28} {'mujoco end':>20} {'exact arc end':>20} {'error at 1.2 m':>15}")
    for k in (0.0, 0.525, 1.05, 2.1, -2.1):
        plan = np.full((1, 4), k)
        a = mj.rollout(plan).positions[0, -1] - world.start[:2]
        b = dd.rollout(plan).positions[0, -1] - world.start[:2]
        label = "straight" if k == 0 else f"constant curvature {k:+.3f}"
        print(
            f"{label:<28} {f'({a[0]:.4f}, {a[1]:.4f})':>20} {f'({b[0]:.4f}, {b[1]:.4f})':>20} "
            f"{np.linalg.norm(a - b) * 1000:>12.1f} mm"
        )


if __name__ == "__main__":
    main()
