"""The real Rerun viewers render our recordings: the native one headless on a software Vulkan
driver, and the web viewer in headless Chromium with SwiftShader WebGL.

Native: starts ``rerun --headless --bind 127.0.0.1`` (lavapipe from Debian's
mesa-vulkan-drivers is enough), opens recordings through rerun's viewer client, seeks to the
last cycle, takes a screenshot, and checks that no view reports an error and that the image
shows what the recording holds. Skips, saying why, only when no Vulkan driver is installed.

Web: ``hillbench view --web`` and ``hillbench run --live web`` serve the web viewer; Debian's
``chromium`` opens the printed URL (tests/browser.py) and the screenshot must show the
recording (the red best path in the World view). Skips only when chromium is not installed
and ``HILLBENCH_REQUIRE_BROWSER`` is unset; CI (.ci/run) installs it and sets that.

``HILLBENCH_SCREENSHOTS=DIR pytest tests/recording/test_viewer.py`` also writes every screenshot to DIR
(``=1``: the README's ``docs/screenshot-robot.png`` and ``docs/screenshot-bowl.png``).
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from browser import Browser, chromium_path
from helpers import REPO, bowl, robot, stop_group, suite, write

from harness.engine.trial import run_trial
from harness.recording import RecordingPolicy, TrialRecorder, spawn_viewer
from harness.scenario import load_suite

#: the real Rerun viewer (Vulkan) and Chromium: `pytest -m "not viewer"` leaves them out
pytestmark = pytest.mark.viewer

ROOT = REPO

ROBOT = robot(targets="[0.2]", budget=1500, stop='"budget"', evaluation='"direct"')
SUITE = suite(
    "viewer", 1, 3, ROBOT,
    bowl(ndiv=6, f=6, targets="[0.0, 0.05]", budget=20000, searchers='["rrhc"]'),
)  # fmt: skip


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


native = pytest.mark.skipif(vulkan_missing() is not None, reason=str(vulkan_missing()))


def browser_missing() -> str | None:
    if chromium_path() is not None:
        return None
    if os.environ.get("HILLBENCH_REQUIRE_BROWSER"):
        return None  # CI: the test must run, and fails loudly without chromium
    return "chromium is not installed (apt-get install chromium); CI installs it"


web = pytest.mark.skipif(browser_missing() is not None, reason=str(browser_missing()))


@pytest.fixture(scope="module")
def recorded(registry, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    write(tmp, SUITE)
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
    import rerun as rr

    started = spawn_viewer(
        headless=True, extra=["--window-size", "1400x860", "--hide-welcome-screen"]
    )
    try:
        client = rr.Viewer.connect(started.grpc_url)
        deadline = time.monotonic() + 60
        while True:  # the port opens before the viewer-control service answers
            try:
                client.get_state()
                break
            except (ConnectionError, RuntimeError, TimeoutError):
                if started.process.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(
                        f"the headless viewer did not come up:\n{started.log.read_text()[-3000:]}"
                    )
                time.sleep(0.2)
        yield client, started.grpc_url, started.log
    finally:
        started.stop()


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


def save_for_docs(png: bytes, name: str, docs: bool = False) -> None:
    """``HILLBENCH_SCREENSHOTS=DIR``: every screenshot to DIR; ``=1``: the web viewer's
    (``docs=True``) to docs/, in 128 colours (the README's ``docs/screenshot-*.png``)."""
    where = os.environ.get("HILLBENCH_SCREENSHOTS")
    if not where:
        return
    if where != "1":
        Path(where).mkdir(parents=True, exist_ok=True)
        (Path(where) / name).write_bytes(png)
        return
    if not docs:
        return
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    img = img.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    out = ROOT / "docs" / name
    out.parent.mkdir(exist_ok=True)
    img.save(out, optimize=True)
    assert out.stat().st_size < 250_000, (out, out.stat().st_size)


def _rendered(viewer, recorded, name: str, first_view: str):
    """The viewer at the end of the ``name`` recording, its four views there, its screenshot
    not blank: the client, its state and the PNG."""
    client, _url, _log = viewer
    _spec, result, path = recorded[name]
    state = open_at_end(client, path, result.cycles)
    check_views(state, [first_view, "Control space", "Cost per cycle", "Events"])
    img, png = screenshot(client, max_size=1400)
    not_blank(img)
    return client, state, png


@native
def test_robot_recording_renders(viewer, recorded):
    client, state, png = _rendered(viewer, recorded, "robot", "World")
    # the world view draws the best path in red over the corridor
    world, _ = screenshot(client, view_by_prefix(state, "World").view_id)
    red = (world[..., 0] > 200) & (world[..., 1] < 90) & (world[..., 2] < 90)
    assert red.sum() > 200, f"best path: {red.sum()} red pixels"
    # viridis-coloured candidate paths (yellow-green) are there too
    yellow = (world[..., 0] > 150) & (world[..., 1] > 150) & (world[..., 2] < 90)
    assert yellow.sum() > 200, f"candidate paths: {yellow.sum()} yellow pixels"
    state = client.get_state()
    check_views(state, ["World"])
    save_for_docs(png, "native-robot.png")


@native
def test_bowl_recording_renders(viewer, recorded):
    client, state, png = _rendered(viewer, recorded, "bowl", "Eq. 1 cost landscape")
    land, _ = screenshot(client, view_by_prefix(state, "Eq. 1").view_id)
    not_blank(land)
    save_for_docs(png, "native-bowl.png")


@native
def test_live_stream_into_the_viewer(viewer, registry, tmp_path):
    """--connect: a worker streams a recorded trial into the running viewer while it runs."""
    client, url, _log = viewer
    write(tmp_path, SUITE)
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


@native
def test_robot_and_bowl_keep_their_own_layouts_in_one_viewer(viewer, recorded):
    """Each kind of layout has its own application id, so the second recording opened in the
    same viewer gets its own blueprint, not the first one's."""
    client, _url, _log = viewer
    _s, robot_result, robot = recorded["robot"]
    _s, bowl_result, bowl = recorded["bowl"]
    state = open_at_end(client, robot, robot_result.cycles)
    check_views(state, ["World: predicted paths", "Control space, 4-D: parallel"])
    state = open_at_end(client, bowl, bowl_result.cycles)
    check_views(state, ["Eq. 1 cost landscape", "Control space, 2-D"])
    assert not any(v.name.startswith("World") for v in state.views if v.visible)


# --------------------------------------------------------------------------- the web viewer


def red_in_world(img: np.ndarray) -> int:
    """Red best-path pixels in the World view (the top-left panel of the layout)."""
    h, w, _ = img.shape
    world = img[int(0.05 * h) : int(0.5 * h), : int(0.6 * w)]
    red = (world[..., 0] > 200) & (world[..., 1] < 90) & (world[..., 2] < 90)
    return int(red.sum())


def viewer_shows_recording(img: np.ndarray) -> bool:
    colours = len(np.unique(img.reshape(-1, 3) // 8, axis=0))
    return img.std() > 10 and colours > 200 and red_in_world(img) > 300


def red_pin_on_landscape(img: np.ndarray) -> int:
    """Red best-pin pixels in the Eq. 1 landscape view (the top-left panel)."""
    h, w, _ = img.shape
    land = img[int(0.05 * h) : int(0.6 * h), : int(0.6 * w)]
    return int(((land[..., 0] > 200) & (land[..., 1] < 90) & (land[..., 2] < 90)).sum())


def landscape_shown(img: np.ndarray) -> bool:
    colours = len(np.unique(img.reshape(-1, 3) // 8, axis=0))
    return img.std() > 10 and colours > 200 and red_pin_on_landscape(img) > 30


def check_in_browser(url: str, tmp_path: Path, name: str, ready=None, docs: str = "") -> None:
    ready = ready or viewer_shows_recording
    with Browser(url, log=tmp_path / "chromium.log") as browser:
        img, png = browser.wait_for(ready, timeout=240)
        time.sleep(3)  # let the start-up notices fade, then the picture for the docs
        img, png = browser.screenshot()
    (tmp_path / f"{name}.png").write_bytes(png)
    save_for_docs(png, f"{name}.png")
    if docs:
        save_for_docs(png, docs, docs=True)
    not_blank(img)
    assert ready(img), (
        f"the web viewer does not show the recording after 240 s; screenshot {tmp_path / name}.png"
    )


def _stop(proc: subprocess.Popen) -> None:
    stop_group(proc)


def _listening(pid: int) -> set[str]:
    import psutil

    out = set()
    for p in [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]:
        try:
            out.update(
                c.laddr.ip for c in p.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN
            )
        except psutil.Error:
            continue
    return out


@web
def test_view_web_in_a_browser(recorded, tmp_path):
    """`hillbench view --web FILE`: prints the URL, serves on 127.0.0.1 only, and Chromium
    shows the recording."""
    _spec, _result, path = recorded["robot"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "view", "--web", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")},
    )
    try:
        line = proc.stdout.readline()
        match = re.search(r"open (http://127\.0\.0\.1:\d+/\?url=\S+)", line)
        assert match, f"no URL printed: {line!r} {proc.stderr.read() if proc.poll() else ''}"
        assert _listening(proc.pid) == {"127.0.0.1"}  # nothing beyond loopback
        check_in_browser(match.group(1), tmp_path, "viewer-web-view", docs="screenshot-robot.png")
    finally:
        _stop(proc)


@web
def test_view_web_shows_eq1_in_a_browser(recorded, tmp_path):
    """The Eq. 1 recording in the web viewer: its landscape with the red best pin (the
    README's second screenshot)."""
    from harness.recording import spawn_web_viewer

    _spec, _result, path = recorded["bowl"]
    viewer = spawn_web_viewer([path])
    try:
        check_in_browser(
            viewer.web_url,
            tmp_path,
            "viewer-web-bowl",
            ready=landscape_shown,
            docs="screenshot-bowl.png",
        )
    finally:
        viewer.stop()


@web
def test_run_live_web_streams_to_a_browser(tmp_path):
    """`hillbench run FILE --live web`: the trials stream to the web viewer as they run, its
    URL is printed, the run is stored as done; the page in Chromium shows the recording."""
    live = write(tmp_path, suite("viewer", 1, 3, ROBOT), "live.toml")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "harness.cli",
            "run",
            str(live),
            "--live",
            "web",
            "--executor",
            "serial",
            "--out",
            str(tmp_path / "out"),
            "--no-report",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env={k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")},
    )
    pid = re.search(r"kill (\d+)", proc.stderr)
    try:
        assert proc.returncode == 0, proc.stdout + proc.stderr
        url = re.search(r"open (http://127\.0\.0\.1:\d+/\?url=\S+)", proc.stderr)
        assert url and pid, proc.stderr
        rrds = list((tmp_path / "out" / "recordings").rglob("*.rrd"))
        assert len(rrds) == 1  # recordings belong to the run's --out directory
        assert _listening(int(pid.group(1))) == {"127.0.0.1"}
        check_in_browser(url.group(1), tmp_path, "viewer-web-live")
    finally:
        if pid:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(int(pid.group(1)), signal.SIGTERM)
