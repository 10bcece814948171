"""The real Rerun viewer, headless on a software Vulkan driver, renders our recordings.

Starts ``rerun --headless --bind 127.0.0.1`` (lavapipe from Debian's mesa-vulkan-drivers is
enough), opens recordings through rerun's viewer client, seeks to the last cycle, takes a
screenshot, and checks that no view reports an error and that the image shows what the
recording holds. Skips, saying why, only when no Vulkan driver is installed.

``HILLBENCH_SCREENSHOTS=1 pytest tests/test_viewer.py`` also writes the README's
``docs/screenshot-robot.png`` and ``docs/screenshot-bowl.png``.
"""

from __future__ import annotations

import ctypes
import glob
import io
import os
import signal
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from harness.recording import RecordingPolicy, TrialRecorder, spawn_viewer
from harness.scenario import load_suite
from harness.trial import run_trial

ROOT = Path(__file__).resolve().parents[1]

SUITE = """
[suite]
name = "viewer"
trials = 1
seed = 3

[[scenario]]
name = "robot"
space = { ndim = 4, ndiv = 3, low = -2.1, high = 2.1 }
simulator = "diff-drive"
heuristic = "path-clearance"
world = { name = "perlin-corridor", preset = "wide" }
targets = [0.2]
budget = 1500
stop = "budget"
evaluation = "direct"
searchers = ["rrhc"]

[[scenario]]
name = "bowl"
space = { ndim = 2, ndiv = 6, low = 0.0, high = 1.0 }
simulator = "identity"
heuristic = { name = "bowl-cosine", f = 6 }
targets = [0.0, 0.05]
budget = 20000
searchers = ["rrhc"]
"""


def vulkan_missing() -> str | None:
    """Why the viewer cannot render here, or None when a Vulkan driver is installed."""
    try:
        ctypes.CDLL("libvulkan.so.1")
    except OSError:
        return "no Vulkan loader (libvulkan.so.1); apt-get install libvulkan1 mesa-vulkan-drivers"
    icds = [
        p
        for d in ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
        for p in glob.glob(f"{d}/*.json")
    ]
    if (
        not icds
        and not os.environ.get("VK_ICD_FILENAMES")
        and not os.environ.get("VK_DRIVER_FILES")
    ):
        return "no Vulkan driver (ICD); apt-get install mesa-vulkan-drivers (software lavapipe)"
    return None


pytestmark = pytest.mark.skipif(vulkan_missing() is not None, reason=str(vulkan_missing()))


@pytest.fixture(scope="module")
def recorded(registry, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    (tmp / "suite.toml").write_text(textwrap.dedent(SUITE))
    suite = load_suite(tmp / "suite.toml", registry)
    policy = RecordingPolicy("first", root=tmp / "recordings")
    out = {}
    for spec in suite.trial_specs():
        recorder = policy.listener_for(spec, spec.identity())
        result = run_trial(spec, registry, listener=recorder)
        assert recorder.error is None, recorder.error
        out[spec.cell.scenario] = (spec, result, policy.path_for(spec))
    return out


@pytest.fixture
def viewer(tmp_path):
    """A fresh headless viewer per test: the viewer keeps one blueprint per application id
    for as long as it runs, so a second kind of recording would get the first one's layout."""
    from rerun.experimental import ViewerClient

    log = tmp_path / "viewer.log"
    url, proc = spawn_viewer(
        headless=True, extra=["--window-size", "1400x860", "--hide-welcome-screen"], log=log
    )
    try:
        client = ViewerClient.connect(url)
        deadline = time.monotonic() + 60
        while True:  # the port opens before the viewer-control service answers
            try:
                client.get_state()
                break
            except ConnectionError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"the headless viewer did not come up:\n{log.read_text()[-3000:]}")
                time.sleep(0.2)
        yield client, url, log
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except Exception:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def open_at_end(client, path: Path, cycles: int):
    """Open a recording, wait for it to load, seek to its last cycle; return its state."""
    client.open(str(path.resolve()))
    deadline = time.monotonic() + 30
    while True:
        state = client.get_state()
        rec = next((r for r in state.recordings if r.store_id == state.active_recording), None)
        timeline = next((t for t in rec.timelines if t.name == "cycle"), None) if rec else None
        if not state.loading and timeline is not None and timeline.end == cycles:
            break
        assert time.monotonic() < deadline, f"{path} did not load: {state}"
        time.sleep(0.2)
    client.set_time("cycle", sequence=cycles, play_state="paused")
    time.sleep(4.0)  # let the start-up notice fade
    return client.get_state()


def screenshot(client, view_id=None, max_size=None) -> np.ndarray:
    from PIL import Image

    png = client.take_screenshot(view_id, max_size=max_size)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")), png


def view_by_prefix(state, prefix: str):
    return next(v for v in state.views if v.name.startswith(prefix))


def check_views(state, names: list[str]) -> None:
    problems = [
        (v.name, r.severity, r.summary)
        for v in state.views
        for r in v.reports
        if r.severity == "error"
    ]
    assert not problems, problems
    shown = [v.name for v in state.views if v.visible]
    for prefix in names:
        assert any(n.startswith(prefix) for n in shown), (prefix, shown)


def not_blank(img: np.ndarray) -> None:
    assert img.shape[0] > 300 and img.shape[1] > 500
    assert img.std() > 10, "uniform image"
    colours = np.unique(img.reshape(-1, 3) // 8, axis=0)
    assert len(colours) > 200, f"only {len(colours)} colours"


def save_for_docs(png: bytes, name: str) -> None:
    if os.environ.get("HILLBENCH_SCREENSHOTS") != "1":
        return
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    img = img.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = ROOT / "docs" / name
    out.parent.mkdir(exist_ok=True)
    img.save(out, optimize=True)
    assert out.stat().st_size < 300_000, (out, out.stat().st_size)


def test_robot_recording_renders(viewer, recorded):
    client, _url, _log = viewer
    _spec, result, path = recorded["robot"]
    state = open_at_end(client, path, result.cycles)
    check_views(state, ["World", "Control space", "Cost per cycle", "Events"])
    img, png = screenshot(client, max_size=1400)
    not_blank(img)
    # the world view draws the best path in red over the corridor
    world, _ = screenshot(client, view_by_prefix(state, "World").view_id)
    red = (world[..., 0] > 200) & (world[..., 1] < 90) & (world[..., 2] < 90)
    assert red.sum() > 200, f"best path: {red.sum()} red pixels"
    # viridis-coloured candidate paths (yellow-green) are there too
    yellow = (world[..., 0] > 150) & (world[..., 1] > 150) & (world[..., 2] < 90)
    assert yellow.sum() > 200, f"candidate paths: {yellow.sum()} yellow pixels"
    state = client.get_state()
    check_views(state, ["World"])
    save_for_docs(png, "screenshot-robot.png")


def test_bowl_recording_renders(viewer, recorded):
    client, _url, _log = viewer
    _spec, result, path = recorded["bowl"]
    state = open_at_end(client, path, result.cycles)
    check_views(state, ["Eq. 1 cost landscape", "Control space", "Cost per cycle", "Events"])
    img, png = screenshot(client, max_size=1400)
    not_blank(img)
    land, _ = screenshot(client, view_by_prefix(state, "Eq. 1").view_id)
    not_blank(land)
    save_for_docs(png, "screenshot-bowl.png")


def test_live_stream_into_the_viewer(viewer, registry, tmp_path):
    """--connect: a worker streams a recorded trial into the running viewer while it runs."""
    client, url, _log = viewer
    (tmp_path / "suite.toml").write_text(textwrap.dedent(SUITE))
    spec = next(
        s
        for s in load_suite(tmp_path / "suite.toml", registry).trial_specs()
        if s.cell.scenario == "bowl"
    )
    policy = RecordingPolicy("first", root=tmp_path / "recordings", connect=url)
    policy.start()
    recorder = policy.listener_for(spec, spec.identity())
    assert isinstance(recorder, TrialRecorder) and recorder.url == url
    result = run_trial(spec, registry, listener=recorder)
    assert recorder.error is None
    deadline = time.monotonic() + 30
    while True:
        state = client.get_state()
        live = [r for r in state.recordings if r.store_id.endswith(spec.identity())]
        ends = [t.end for r in live for t in r.timelines if t.name == "cycle"]
        if ends and ends[0] == result.cycles:
            break
        assert time.monotonic() < deadline, f"live data did not arrive: {state.recordings}"
        time.sleep(0.2)
    assert policy.path_for(spec).exists()  # streamed and saved
