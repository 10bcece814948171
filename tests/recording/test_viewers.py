"""Viewers own their ports and processes: what hillbench starts, it (or the printed `kill PID`)
stops, all of it; a port it cannot have is an error before any URL is printed; bad addresses
and ports are one line naming the reason; damaged recordings are named in one line.

Only loopback addresses are listened on here.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import bowl, suite, write

from harness.recording import viewers
from harness.recording.viewers import ViewerError

psutil = pytest.importorskip("psutil")

SUITE = suite("procs", 1, 5, bowl("eq1", ndiv=4, f=6, budget=300, searchers='["rrhc"]'))

NO_DISPLAY = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}


def hillbench(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "harness.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=NO_DISPLAY,
        **kw,
    )


def session_of(pid: int) -> list[int]:
    """Every live process in the session led by ``pid`` (the viewer's session)."""
    out = []
    for p in psutil.process_iter(["pid", "status"]):
        try:
            if os.getsid(p.pid) == pid and p.info["status"] != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except (ProcessLookupError, PermissionError, psutil.Error):
            continue
    return out


def gone_within(pid: int, seconds: float = 10.0) -> list[int]:
    """The viewer's session after ``seconds`` at most: [] when every process is gone."""
    deadline = time.monotonic() + seconds
    while True:
        left = session_of(pid)
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.2)


def listeners_within(port: int, seconds: float = 10.0) -> list[str]:
    """Who still accepts connections on ``port`` after ``seconds`` at most: [] when nobody."""
    deadline = time.monotonic() + seconds
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
        except OSError:
            return []
        if time.monotonic() > deadline:
            import psutil

            return [
                f"{c.pid}: {psutil.Process(c.pid).cmdline() if c.pid else '?'}"
                for c in psutil.net_connections("tcp")
                if c.laddr and c.laddr.port == port and c.status == psutil.CONN_LISTEN
            ] or [f"something on {port}"]
        time.sleep(0.2)


def kill_session(pid: int) -> None:
    for p in session_of(pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(p, signal.SIGKILL)


@pytest.fixture(scope="module")
def recording(registry, tmp_path_factory) -> Path:
    from harness.engine.trial import run_trial
    from harness.recording import TrialRecorder
    from harness.scenario import load_suite

    tmp = tmp_path_factory.mktemp("procs")
    write(tmp, SUITE, "s.toml")
    spec = load_suite(tmp / "s.toml", registry).trial_specs()[0]
    path = tmp / "good.rrd"
    recorder = TrialRecorder(path, spec.identity())
    run_trial(spec, registry, listener=recorder)
    assert recorder.error is None
    return path


def start_view_web(path: Path) -> tuple[subprocess.Popen, int, str]:
    proc = hillbench("view", "--web", str(path))
    line = proc.stdout.readline()
    assert "open http://127.0.0.1:" in line, (line, proc.poll() and proc.stderr.read())
    err = proc.stderr.readline()
    viewer = int(re.search(r"\(pid (\d+)\)", err).group(1))
    assert f"`kill {proc.pid}`" in err, err
    return proc, viewer, line


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_stopping_view_web_stops_the_whole_viewer(recording, sig):
    """SIGTERM (kill), Ctrl-C, even SIGKILL of `hillbench view --web`: no viewer process is
    left 10 s later (the rerun binary is started directly, in its own session, and dies with
    hillbench)."""
    proc, viewer, _ = start_view_web(recording)
    try:
        assert session_of(viewer) == [viewer]  # one process: the rerun binary itself
        assert psutil.Process(viewer).ppid() == proc.pid
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
        assert gone_within(viewer) == []
        if sig != signal.SIGKILL:
            assert proc.returncode == 130
    finally:
        proc.kill()
        kill_session(viewer)


def test_kill_pid_printed_by_live_web_stops_everything(tmp_path):
    """`hillbench run --live web` prints `kill PID`; that stops every viewer process."""
    write(tmp_path, SUITE, "s.toml")
    proc = hillbench(
        "run",
        str(tmp_path / "s.toml"),
        "--live",
        "web",
        "--executor",
        "serial",
        "--no-report",
        "--no-estimate",
        "--out",
        str(tmp_path / "out"),
    )
    out, err = proc.communicate(timeout=300)
    pid = int(re.search(r"`kill (\d+)` stops it", err).group(1))
    try:
        assert proc.returncode == 0, out + err
        assert session_of(pid) == [pid]  # the viewer outlives the run, as said
        port = int(re.search(r"open http://127\.0\.0\.1:(\d+)/", err).group(1))
        os.kill(pid, signal.SIGTERM)
        assert gone_within(pid) == []
        assert listeners_within(port) == []  # and its port is free again
    finally:
        kill_session(pid)


def test_live_on_a_stored_suite_says_why_nothing_streams(tmp_path):
    write(tmp_path, SUITE, "s.toml")
    base = ["run", str(tmp_path / "s.toml"), "--executor", "serial", "--no-report"]
    base += ["--no-estimate", "--out", str(tmp_path / "out")]
    first = hillbench(*base)
    first.communicate(timeout=300)
    assert first.returncode == 0
    proc = hillbench(*base, "--live", "web")
    out, err = proc.communicate(timeout=300)
    pid = int(re.search(r"`kill (\d+)` stops it", err).group(1))
    try:
        assert proc.returncode == 0, out + err
        said = [ln for ln in (out + err).splitlines() if "nothing to stream" in ln]
        assert len(said) == 1, out + err
        assert "already stored" in said[0] and "hillbench view --web" in said[0]
    finally:
        os.kill(pid, signal.SIGTERM)
        assert gone_within(pid) == []


def test_a_held_port_is_an_error_before_any_url(recording):
    """Another program on the page's port, or on the proxy's (PORT+1): one line, status 2, no
    URL (which would have opened that program's server)."""
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        for asked in (port, port - 1):
            t0 = time.monotonic()
            proc = hillbench("view", "--web", str(recording), "--port", str(asked))
            out, err = proc.communicate(timeout=60)
            assert proc.returncode == 2 and out == "", (out, err)
            lines = err.strip().splitlines()
            assert len(lines) == 1 and f"port {port} on 127.0.0.1 is in use" in lines[0], err
            assert time.monotonic() - t0 < 20


@pytest.mark.parametrize(
    ("flag", "value", "reason"),
    [
        ("--bind", "localhost", "not an IP address"),
        ("--bind", "999.1.1.1", "not an IP address"),
        ("--bind", "192.0.2.1", "cannot listen there (Cannot assign requested address)"),
        ("--port", "70000", "expected 1 to 65534"),
        ("--port", "0", "expected 1 to 65534"),
    ],
)
def test_bind_and_port_mistakes_are_one_line(recording, flag, value, reason):
    t0 = time.monotonic()
    proc = hillbench("view", "--web", str(recording), flag, value)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and reason in lines[0] and value in lines[0], err
    assert "Traceback" not in err and "--help" not in err
    assert time.monotonic() - t0 < 20  # not rerun's 30 s wait for a port that never opens


def test_a_viewer_that_fails_is_stopped_and_quoted(monkeypatch):
    """When rerun itself refuses (here an unknown flag), its own error line is quoted, its log
    folder is private, and nothing of it is left running."""
    started = []
    real = subprocess.Popen

    def spy(*a, **kw):
        p = real(*a, **kw)
        started.append(p)
        return p

    monkeypatch.setattr(viewers.subprocess, "Popen", spy)
    port = viewers.free_port()
    cmd = [viewers.rerun_executable(), "--no-such-flag", "--port", str(port)]
    with pytest.raises(ViewerError) as caught:
        viewers._start(cmd, [port], "127.0.0.1", detach=True, timeout=20)
    text = str(caught.value)
    assert "error: unexpected argument '--no-such-flag'" in text, text
    assert "For more information" not in text
    log = Path(re.search(r"log (\S+)\)", text).group(1))
    assert stat.S_IMODE(log.parent.stat().st_mode) == 0o700
    assert log.parent.name.startswith(viewers.LOG_PREFIX)
    assert started and all(p.poll() is not None for p in started)


def test_logs_are_private_and_removed_when_stopped():
    viewer = viewers.spawn_web_viewer()
    try:
        folder = viewer.log.parent
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
        assert folder.name.startswith(viewers.LOG_PREFIX) and Path(folder).parent == Path(
            __import__("tempfile").gettempdir()
        )
        assert viewer.log.stat().st_size > 0
    finally:
        viewer.stop()
    assert not folder.exists()
    assert gone_within(viewer.pid) == []


def test_an_address_beyond_loopback_warns(monkeypatch):
    """--bind 0.0.0.0 says the viewer is open to the network without authentication (the test
    starts nothing there: the claim and the start are replaced)."""
    said: list[str] = []
    monkeypatch.setattr(viewers, "_claim", lambda host, port: port or 40000)
    monkeypatch.setattr(viewers, "free_port", lambda host: 40000 + len(said) + 7)

    class Stop(Exception):
        pass

    def no_start(*a, **kw):
        raise Stop

    monkeypatch.setattr(viewers, "_start", no_start)
    with pytest.raises(Stop):
        viewers.spawn_web_viewer(bind="0.0.0.0", port=9090, say=said.append)
    assert len(said) == 1 and "0.0.0.0" in said[0] and "without authentication" in said[0]
    assert "9090, 9091" in said[0]
    for loopback in ("127.0.0.1", "::1", "127.0.0.2"):
        assert viewers.exposure_warning(loopback, [1]) is None


def test_damaged_recordings_are_named_in_one_line(recording, tmp_path):
    data = recording.read_bytes()
    root = tmp_path / "recs"
    root.mkdir()
    (root / "good.rrd").write_bytes(data)
    (root / "half.rrd").write_bytes(data[: len(data) // 2])
    (root / "junk.rrd").write_bytes(b"not a recording\n" * 20)
    (root / "empty.rrd").write_bytes(b"")
    proc = hillbench("recordings", str(root))
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, (out, err)
    assert "?" not in out and "RuntimeError" not in out
    assert "4 recordings, 3 damaged" in out
    lines = err.strip().splitlines()
    assert len(lines) == 3, err  # no rerun warnings, Python's or Rust's
    assert any(f"{root / 'half.rrd'}: truncated" in ln for ln in lines)
    assert any(f"{root / 'junk.rrd'}: not a Rerun recording" in ln for ln in lines)
    assert any(f"{root / 'empty.rrd'}: empty file" in ln for ln in lines)
    # view: a truncated file is said, then opened; a file that is not a recording is an error
    proc = hillbench("view", "--web", "--print", str(root / "half.rrd"))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and len(err.strip().splitlines()) == 1
    assert "truncated" in err and "up to its last complete message" in err
    for name in ("junk.rrd", "empty.rrd"):
        proc = hillbench("view", "--web", "--print", str(root / name))
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2 and len(err.strip().splitlines()) == 1, err
        assert str(root / name) in err
