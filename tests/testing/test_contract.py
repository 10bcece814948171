"""The contract kit over every registered plugin, and the kit itself catching broken plugins."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import corridor, drive, suite, write

from harness import BaseSearcher, Rollout, load_registry
from harness import testing as kit
from harness.testing import (
    ContractSkipped,
    check_heuristic,
    check_searcher,
    check_simulator,
    check_world,
    run_contract,
)

REGISTRY = load_registry()
ALL = list(REGISTRY.all())


@pytest.mark.parametrize("reg", ALL, ids=[f"{r.kind}:{r.name}" for r in ALL])
def test_every_registered_plugin_keeps_the_contract(reg):
    try:
        failures = run_contract(reg, REGISTRY)
    except ContractSkipped as err:
        pytest.skip(str(err))
    assert not failures, "\n".join(failures)


# Exhaustive variants beyond the cases the searchers' own ``contract`` dicts name (other
# batch sizes), so exhaustion is checked across batch boundaries too.
EXHAUSTIVE = [
    ("grid-refinement", {}),
    ("grid-refinement", {"order": "shuffled", "batch": 3}),
    ("random", {"replacement": False}),
    ("random", {"replacement": False, "batch": 5}),
]


@pytest.mark.parametrize(("name", "options"), EXHAUSTIVE, ids=lambda x: str(x))
def test_finite_searchers_propose_every_configuration_exactly_once(name, options):
    check_searcher(REGISTRY.get("searcher", name).factory, options, name=name, exhaustive=True)


@pytest.mark.parametrize(
    "options",
    [{"neighbourhood": "full"}, {"memory": True}, {"memory": True, "neighbourhood": "full"}],
)
def test_rrhc_variants_keep_the_contract(options):
    check_searcher(REGISTRY.get("searcher", "rrhc").factory, options, name="rrhc")


def test_a_searcher_that_never_exhausts_is_refused_as_exhaustive():
    with pytest.raises(
        AssertionError, match="declared exhaustive, but it had not returned an empty batch"
    ):
        check_searcher(
            REGISTRY.get("searcher", "rrhc").factory,
            name="rrhc",
            exhaustive=True,
            spaces=[{"ndim": 2, "ndiv": 1}],
            through_loop=False,
        )


# --------------------------------------------------------------------- broken searchers


class Good(BaseSearcher):
    """A correct baseline: random configurations in batches of 3."""

    def ask(self):
        return self.space.sample(self.rng, 3)

    def tell(self, batch, costs):
        pass


class OutOfBounds(Good):
    def ask(self):
        b = super().ask()
        b[0, 0] = self.space.max_index + 1
        return b


class FloatBatch(Good):
    def ask(self):
        return super().ask().astype(float)


class WrongWidth(Good):
    def ask(self):
        return np.zeros((2, self.space.ndim + 1), dtype=np.int64)


class GlobalRandom(Good):
    def ask(self):
        return np.random.randint(0, self.space.max_index + 1, size=(3, self.space.ndim)).astype(
            np.int64
        )


class TellFailsOnTies(Good):
    def tell(self, batch, costs):
        if len(set(costs.tolist())) < len(costs):
            raise ValueError("ties")


class NumpyEvent(Good):
    def ask(self):
        b = super().ask()
        self.emit("restart", at=b[0])  # an ndarray, not a list
        return b


class LyingMove(Good):
    def tell(self, batch, costs):
        self.emit("move", src=batch[0].tolist(), dst=batch[1].tolist(), cost=float(costs[1]) + 1.0)


class OversizedSweep(Good):
    def ask(self):
        b = super().ask()
        self.emit("sweep", src=b[0].tolist(), n=5, offset=0)
        return b


class ResumesAfterExhaustion(Good):
    def __init__(self, space, rng):
        super().__init__(space, rng)
        self.calls = 0

    def ask(self):
        self.calls += 1
        return self.empty() if self.calls == 2 else super().ask()


class QuitsEarly(Good):
    def __init__(self, space, rng):
        super().__init__(space, rng)
        self.calls = 0

    def ask(self):
        self.calls += 1
        return super().ask() if self.calls == 1 else self.empty()


class Repeats(BaseSearcher):
    """Raster order, but the first configuration twice: exhausts having covered the space."""

    def __init__(self, space, rng):
        super().__init__(space, rng)
        self.order = np.concatenate([[0], np.arange(space.n_config)])
        self.pos = 0

    def ask(self):
        chunk = self.order[self.pos : self.pos + 4]
        self.pos += len(chunk)
        return self.space.unflat(chunk) if len(chunk) else self.empty()

    def tell(self, batch, costs):
        pass


class Hangs(Good):
    def tell(self, batch, costs):
        if np.all(costs == costs[0]):  # the plateau
            while True:
                pass


BROKEN = [
    (OutOfBounds, r"ask\(\) proposed \[\d+(, \d+)*\] \(row 0\), outside the space"),
    (FloatBatch, r"ask\(\) returned dtype float64; expected int64"),
    (WrongWidth, r"ask\(\) returned shape \(2, \d\); expected \(n, \d\)"),
    (GlobalRandom, r"not deterministic: with the same seed, ask #1 gave"),
    (
        TellFailsOnTies,
        r"landscape '\w+', ask #\d+: tell\(\) of the 3-row batch it asked raised ValueError: ties",
    ),
    (NumpyEvent, r"event 'restart' data \{'at': array\(\[\d+\]\)\} is not JSON-able"),
    (LyingMove, r"event 'move' to \[.*\] reports cost .*, but that configuration costs"),
    (
        OversizedSweep,
        r"event 'sweep' says rows 0\.\.5 of the next batch are neighbours, but the batch has 3 rows",
    ),
    (
        ResumesAfterExhaustion,
        r"after an empty batch, ask\(\) returned shape \(3, \d\); exhaustion is final",
    ),
    (QuitsEarly, r"exhausted \(empty batch\) after 3 proposals without ever proposing"),
]


@pytest.mark.parametrize(("cls", "message"), BROKEN, ids=[c.__name__ for c, _ in BROKEN])
def test_the_kit_names_what_a_broken_searcher_does(cls, message):
    with pytest.raises(AssertionError, match=message) as info:
        check_searcher(cls, through_loop=False)
    assert f"searcher {cls.__name__!r}" in str(info.value)
    assert "space ndim=" in str(info.value)


def test_the_baseline_passes():
    check_searcher(Good)


def test_declared_exhaustive_repeats_are_named():
    check_searcher(Repeats, through_loop=False)  # a repeat is legal for an ordinary searcher
    with pytest.raises(
        AssertionError, match=r"declared exhaustive, but proposed \[0(, 0)*\] 2 times"
    ):
        check_searcher(Repeats, exhaustive=True, through_loop=False)


def test_an_endless_loop_fails_instead_of_hanging(monkeypatch):
    monkeypatch.setattr(kit.common, "TIMEOUT_S", 0.2)  # read at each call
    with pytest.raises(AssertionError, match=r"did not return within 0.2 s"):
        check_searcher(Hangs, landscapes=("plateau",), through_loop=False)


def test_the_trial_loop_check_sees_a_searcher_raising_inside_it():
    class FailsLate(Good):
        asks = 0  # over every instance: the direct drives make about 65 asks, the loop more

        def ask(self):
            FailsLate.asks += 1
            if FailsLate.asks > 80:
                raise RuntimeError("late")
            return super().ask()

    check_searcher(FailsLate, through_loop=False, spaces=[{"ndim": 2, "ndiv": 2}], cycles=30)
    FailsLate.asks = 0
    with pytest.raises(
        AssertionError, match=r"through the trial loop .* budget 60: .*RuntimeError: late"
    ):
        check_searcher(FailsLate, spaces=[{"ndim": 2, "ndiv": 2}], cycles=30)


# --------------------------------------------------------------------- broken heuristics


class Sphere:
    """A correct baseline heuristic."""

    def __init__(self, space, rng, world=None):
        self.space = space
        self.c = space.values(space.sample(rng, 1)[0])

    def cost(self, rollout):
        return np.sum((rollout.controls - self.c) ** 2, axis=-1)

    def global_minimum(self):
        return 0.0


class ShortCosts(Sphere):
    def cost(self, rollout):
        return super().cost(rollout)[:-1]


class NaNCosts(Sphere):
    def cost(self, rollout):
        c = super().cost(rollout)
        c[-1] = np.nan
        return c


class IntCosts(Sphere):
    def cost(self, rollout):
        return np.zeros(len(rollout), dtype=np.int64)


class Unseeded(Sphere):
    """Ignores its rng: its centre comes from fresh OS entropy.

    Drawn anywhere in the box, not on the grid: a grid point of the kit's 125-configuration
    space made two instances coincide one time in 125, and the kit then (rightly) saw nothing.
    """

    def __init__(self, space, rng, world=None):
        super().__init__(space, rng, world)
        self.c = np.random.default_rng().uniform(space.low, space.high, space.ndim)


class BatchCoupled(Sphere):
    def cost(self, rollout):
        c = super().cost(rollout)
        return c - c.min()  # each cost depends on the rest of the batch


class WrongMinimum(Sphere):
    def global_minimum(self):
        return -1.0


class WrongCount(Sphere):
    def count_at_most(self, threshold):
        return 1


HEURISTICS = [
    (ShortCosts, r"cost\(\) returned shape \(0,\) for a batch of 1; expected \(1,\)"),
    (NaNCosts, r"cost\(\) returned nan for row 0; costs must be finite"),
    (IntCosts, r"cost\(\) returned dtype int64; expected float64"),
    (Unseeded, r"not deterministic: two instances built with the same seed give different costs"),
    (BatchCoupled, r"row 0 of a batch of 3 costs .*, alone it costs"),
    (WrongMinimum, r"global_minimum\(\) = -1.0, but the grid's minimum is 0.0"),
    (WrongCount, r"count_at_most\(.*\) = 1, but \d+ configurations cost at most that"),
]


def test_two_unseeded_instances_never_coincide():
    """The Unseeded fixture must differ every time, or its test fails one run in n_config."""
    space = kit.simulator._as_space(None)  # the space check_heuristic uses by default
    probe = Rollout(controls=space.values(space.sample(np.random.default_rng(0), 16)))
    for _ in range(2000):
        a, b = (Unseeded(space, np.random.default_rng(0)) for _ in range(2))
        assert not np.array_equal(a.cost(probe), b.cost(probe))


def test_an_instance_that_matches_its_twin_by_chance_is_still_caught():
    """The kit builds four instances from one seed: a heuristic whose second instance happens
    to equal the first (one draw of K possible ones coinciding) is caught by the third."""
    built = []

    class SometimesSame(Sphere):
        def __init__(self, space, rng, world=None):
            super().__init__(space, rng, world)
            built.append(self)
            if len(built) % 4 == 3:  # the kit's third instance from the seed
                self.c = self.c + 0.5

    with pytest.raises(AssertionError, match="not deterministic: two instances built with"):
        check_heuristic(SometimesSame)


# --------------------------------------------------------------------- simulators and worlds


class Line:
    """A correct baseline simulator: a straight line per control."""

    def __init__(self, space, world=None):
        self.t = np.linspace(0, 1, 5)

    def rollout(self, controls):
        pos = np.stack([controls[:, :1] * self.t, controls[:, 1:2] * self.t], axis=-1)
        return Rollout(
            controls=controls, positions=pos, headings=np.zeros(pos.shape[:2]), travel=self.t
        )


class DropsControls(Line):
    def rollout(self, controls):
        r = super().rollout(controls)
        return Rollout(controls=r.controls[:, :1], positions=r.positions)


class BadPositions(Line):
    def rollout(self, controls):
        return Rollout(controls=controls, positions=np.zeros((len(controls), 5, 3)))


class Noisy(Line):
    def rollout(self, controls):
        r = super().rollout(controls)
        r.positions = r.positions + np.random.default_rng().normal(size=r.positions.shape)
        return r


class NotARollout(Line):
    def rollout(self, controls):
        return {"controls": controls}


SIMULATORS = [
    (DropsControls, r"Rollout.controls has shape \(1, 1\); expected \(1, 3\)"),
    (BadPositions, r"Rollout.positions has shape \(1, 5, 3\); expected \(1, points, 2\)"),
    (Noisy, r"not deterministic: Rollout.positions differs"),
    (NotARollout, r"rollout\(\) returned dict; expected harness.Rollout"),
]


@pytest.mark.parametrize(
    ("check", "good", "cls", "message"),
    [(check_heuristic, Sphere, *case) for case in HEURISTICS]
    + [(check_simulator, Line, *case) for case in SIMULATORS],
    ids=[c.__name__ for c, _ in HEURISTICS + SIMULATORS],
)
def test_the_kit_passes_the_good_heuristic_or_simulator_and_names_the_broken(
    check, good, cls, message
):
    check(good)
    with pytest.raises(AssertionError, match=message):
        check(cls)


class World:
    def __init__(self, rng, *, size: float = 1.0):
        self.size = float(rng.uniform(0, size))

    def describe(self):
        return {"size": self.size}


class UnseededWorld(World):
    def __init__(self, rng, *, size: float = 1.0):
        super().__init__(np.random.default_rng(), size=size)


class ArrayWorld(World):
    def describe(self):
        return {"size": np.float32(self.size)}


def test_the_kit_checks_worlds():
    check_world(World)
    check_world(World, {"size": 3.0})
    with pytest.raises(
        AssertionError, match="not deterministic: two worlds built with the same seed"
    ):
        check_world(UnseededWorld)
    with pytest.raises(AssertionError, match=r"describe\(\) is not JSON-able"):
        check_world(ArrayWorld)


def test_run_contract_reports_failures_as_strings():
    from harness.registry.registry import Registration

    reg = Registration("searcher", "oob", OutOfBounds, "tests")
    failures = run_contract(reg)
    assert len(failures) == 1
    assert re.search(r"searcher 'oob' on space .* outside the space", failures[0])
    assert run_contract(Registration("heuristic", "sphere", Sphere, "tests")) == []
    assert run_contract(Registration("world", "w", World, "tests")) == []


def test_hillbench_plugins_check_exit_status(capsys, monkeypatch):
    from harness.cli import main

    assert main(["plugins", "--check", "--only", "rrhc", "--only", "identity"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^ok +searcher rrhc", out, re.M) and "2 passed, 0 failed" in out

    monkeypatch.setenv("HILLBENCH_PLUGINS", "contract_broken_plugin")
    monkeypatch.syspath_prepend(str(_broken_plugin_dir()))
    assert main(["plugins", "--check", "--only", "broken-oob"]) == 1
    out = capsys.readouterr().out
    assert re.search(r"^FAIL +searcher broken-oob +\(contract_broken_plugin\)", out, re.M)
    assert "outside the space" in out and "0 passed, 1 failed" in out


def _broken_plugin_dir():
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp(prefix="hb-broken-"))
    (d / "contract_broken_plugin.py").write_text(
        "import numpy as np\n"
        "from harness import BaseSearcher, hookimpl\n"
        "class Oob(BaseSearcher):\n"
        "    '''Proposes outside the space.'''\n"
        "    def ask(self):\n"
        "        return np.full((1, self.space.ndim), self.space.max_index + 1, dtype=np.int64)\n"
        "    def tell(self, batch, costs):\n"
        "        pass\n"
        "@hookimpl\n"
        "def register_searchers(register):\n"
        "    register('broken-oob', Oob)\n"
    )
    return d


# ------------------------------------------------ scene() and advance() (closed-loop simulators)

_CL_SPACE = {"ndim": 4, "ndiv": 3, "low": -2.1, "high": 2.1}


def _bicycle(**methods):
    """A diff-drive with some methods replaced: the broken third-party simulators."""
    from plugins.simulators.diff_drive import DiffDrive

    return type("Bicycle", (DiffDrive,), methods)


def _bad_advance_str(self, control, segments):
    return "path"


def _bad_advance_drift(self, control, segments):
    out = DiffDriveAdvance(self, control, segments)
    out.positions = out.positions + 0.05
    return out


def DiffDriveAdvance(sim, control, segments):  # noqa: N802 - the parent's method
    from plugins.simulators.diff_drive import DiffDrive

    return DiffDrive.advance(sim, control, segments)


def _bad_advance_stays(self, control, segments):
    start = self.start
    out = DiffDriveAdvance(self, control, segments)
    self.start = start
    return out


def _bad_scene_labels(self):
    from harness.scene import Points, Scene

    return Scene(items={"p": Points(np.zeros((3, 2)), labels=["one"])})


def _bad_scene_raises(self):
    return self.no_such_attribute


@pytest.mark.parametrize(
    "methods, says",
    [
        ({"advance": _bad_advance_str}, r"advance\(control, 4\) returned str; expected a one-row"),
        ({"advance": _bad_advance_drift}, r"first point .* is not the first point of rollout"),
        ({"advance": _bad_advance_stays}, r"advance\(\) must make the pose reached the new start"),
        ({"scene": _bad_scene_labels}, r"scene\(\) item 'p' has 1 labels for 3 elements"),
        ({"scene": lambda self: "a scene"}, r"scene\(\) returned str, expected a Scene"),
        (
            {"scene": _bad_scene_raises},
            r"scene\(\) raised AttributeError: .*no_such_attribute' \(at .*test_contract.py:\d+\)",
        ),
    ],
)
def test_the_kit_checks_scene_and_advance_and_names_the_plugins_line(methods, says):
    from harness.testing import check_simulator

    check_simulator(_bicycle(), name="bicycle", space=_CL_SPACE)  # the unbroken one passes
    with pytest.raises(AssertionError, match=says):
        check_simulator(_bicycle(**methods), name="bicycle", space=_CL_SPACE)


def test_the_kit_checks_a_world_and_a_heuristic_scene():
    from harness.scene import Landscape, Scene
    from harness.testing import check_heuristic, check_world
    from plugins.heuristics.bowl_cosine import BowlCosine
    from plugins.worlds.perlin_corridor import PerlinCorridor

    check_world(PerlinCorridor, {"length": 1.0}, name="perlin-corridor")
    flat = type("Flat", (PerlinCorridor,), {"scene": lambda self: Scene(frame=(0, 0, 0, 1))})
    with pytest.raises(AssertionError, match=r"frame \(0, 0, 0, 1\) is not"):
        check_world(flat, {"length": 1.0}, name="flat")
    wrong = type(
        "Wrong", (BowlCosine,), {"scene": lambda self: Scene(landscape=Landscape(np.zeros(2)))}
    )
    with pytest.raises(AssertionError, match=r"landscape: through has shape \(2,\)"):
        check_heuristic(wrong, name="wrong", space={"ndim": 3, "ndiv": 2})


def test_a_drive_names_a_simulator_whose_advance_returns_no_path(tmp_path):
    from harness.engine.drive import run_drive
    from harness.errors import HillbenchError
    from harness.registry.registry import PluginError, load_registry

    plugin = tmp_path / "bicycle_plugin.py"
    plugin.write_text(
        "from harness import hookimpl\n"
        "from plugins.simulators.diff_drive import DiffDrive\n\n"
        "class Bicycle(DiffDrive):\n"
        "    def advance(self, control, segments):\n"
        "        return 'path'\n\n"
        "@hookimpl\ndef register_simulators(register):\n    register('bicycle', Bicycle)\n"
    )
    world = corridor(None, length=2.0, resolution=0.002)
    bicycle = drive("d", cycles_per_step=10, max_steps=3, simulator='"bicycle"', world=world)
    scenario = write(tmp_path, suite("b", 1, 1, bicycle), "s.toml")
    from harness.scenario import load_suite

    registry = load_registry([str(plugin)])
    (spec,) = load_suite(scenario, registry).trial_specs()
    with pytest.raises(PluginError, match=r"simulator 'bicycle' advance\(\) returned str"):
        run_drive(spec, registry)
    assert issubclass(PluginError, HillbenchError)
