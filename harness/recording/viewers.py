"""Viewer processes: the native Rerun viewer, or the web viewer with its gRPC server.

Both are the ``rerun`` command of this environment, started with ``--bind`` (127.0.0.1 unless
the user passes another address), so nothing listens beyond this machine by default. The web
viewer (``rerun --serve-web``) serves the viewer's HTML and Wasm on one port and a gRPC proxy
on another; the browser page connects to the proxy, and hillbench's workers stream to it. The
proxy buffers what it receives (up to 1 GiB), so a page opened late still sees everything.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from harness.errors import HillbenchError

LOOPBACK = "127.0.0.1"
_WILDCARD = ("0.0.0.0", "::", "")


class ViewerError(HillbenchError):
    """A viewer cannot be started here; the message is one line that names the fix."""


@dataclass
class Viewer:
    """A viewer process hillbench started: ``kind`` is ``"native"`` or ``"web"``."""

    kind: str
    grpc_url: str
    web_url: str | None
    process: subprocess.Popen
    log: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    def stop(self) -> None:
        """Stop the viewer and wait for it (tests and ``hillbench view --web`` on Ctrl-C)."""
        import signal

        if self.process.poll() is not None:
            return
        try:
            os.killpg(self.process.pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            self.process.terminate()
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def has_display() -> bool:
    """Whether a native viewer window can open here (macOS and Windows always can)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


NO_DISPLAY = "no display here (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def rerun_executable() -> str:
    """The ``rerun`` CLI of this environment (next to the interpreter), else the one on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.exists():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun viewer is not installed; pip install rerun-sdk")
    return found


def free_port(host: str = LOOPBACK) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host if host not in _WILDCARD else LOOPBACK, 0))
        return int(s.getsockname()[1])


def _reach(bind: str) -> str:
    """The address to connect to a server bound to ``bind`` from this machine."""
    return LOOPBACK if bind in _WILDCARD else bind


def public_host(bind: str) -> str:
    """The host name to put in the URLs printed for the user."""
    if bind in _WILDCARD:
        return socket.getfqdn()
    return f"[{bind}]" if ":" in bind else bind


def wait_for_port(
    port: int,
    timeout: float = 20.0,
    process: subprocess.Popen | None = None,
    host: str = LOOPBACK,
) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return
        except OSError:
            if process is not None and process.poll() is not None:
                raise RuntimeError(f"the viewer exited with code {process.returncode}") from None
            if time.monotonic() > deadline:
                raise RuntimeError(f"nothing listens on {host}:{port} after {timeout} s") from None
            time.sleep(0.1)


def _start(
    cmd: list[str],
    ports: list[int],
    host: str,
    log: Path,
    detach: bool,
    timeout: float = 30.0,
) -> subprocess.Popen:
    with open(log, "ab") as out:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=detach,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        for port in ports:
            wait_for_port(port, timeout=timeout, process=proc, host=host)
    except RuntimeError as err:
        proc.kill()
        proc.wait()
        text = re.sub(r"\x1b\[[0-9;]*m", "", log.read_text(errors="replace"))
        lines = [ln for ln in text.splitlines() if ln.strip()]
        last = lines[-1].strip() if lines else ""
        raise ViewerError(f"{err} ({' '.join(cmd[:2])} ...; its log {log}: {last})") from err
    return proc


def spawn_viewer(
    port: int | None = None,
    headless: bool = False,
    extra: list[str] | None = None,
    log: Path | None = None,
    detach: bool = True,
    bind: str = LOOPBACK,
) -> tuple[str, subprocess.Popen]:
    """Start the native ``rerun`` viewer listening on ``bind``; return its URL and process.

    ``rr.spawn`` binds 0.0.0.0, so the viewer is started here with ``--bind``. Without a
    display (and not ``headless``) it cannot open a window: :class:`ViewerError` says so
    before anything is started. Its output goes to ``log`` (default:
    ``rerun-viewer-<port>.log`` in the temp directory), quoted if it does not come up.
    """
    if not headless and not has_display():
        raise ViewerError(f"cannot open the native viewer: {NO_DISPLAY}")
    port = port or free_port(bind)
    cmd = [rerun_executable(), "--bind", bind, "--port", str(port), "--expect-data-soon"]
    if headless:
        cmd.append("--headless")
    cmd.extend(extra or [])
    log = Path(log) if log is not None else Path(tempfile.gettempdir()) / f"rerun-viewer-{port}.log"
    proc = _start(cmd, [port], _reach(bind), log, detach)
    return f"rerun+http://{public_host(bind)}:{port}/proxy", proc


def web_command(
    paths: list[Path] | tuple = (), port: int | None = None, bind: str = LOOPBACK
) -> tuple[list[str], int, int]:
    """The ``rerun --serve-web`` command, the web page's port and the gRPC proxy's port.

    ``port``: the page's port (default: a free one); the gRPC proxy listens on the next port
    when ``port`` is given (so an SSH tunnel forwards ``port`` and ``port + 1``), on a free
    one otherwise.
    """
    if port is not None:
        web, grpc = int(port), int(port) + 1
    else:
        web, grpc = free_port(bind), free_port(bind)
        while grpc == web:
            grpc = free_port(bind)
    cmd = [
        rerun_executable(),
        "--serve-web",
        "--bind",
        bind,
        "--port",
        str(grpc),
        "--web-viewer-port",
        str(web),
    ]
    if _reach(bind) != LOOPBACK:  # the proxy only answers pages from localhost by default
        cmd += ["--cors-allow-origin", f"http://{public_host(bind)}:{web}"]
    return cmd + [str(p) for p in paths], web, grpc


def spawn_web_viewer(
    paths: list[Path] | tuple = (),
    port: int | None = None,
    bind: str = LOOPBACK,
    log: Path | None = None,
    detach: bool = True,
) -> Viewer:
    """Serve the Rerun web viewer and its gRPC proxy on ``bind``, showing ``paths`` (``.rrd``)
    and whatever is streamed to the proxy; returns once both listen (see :func:`web_command`)."""
    cmd, web, grpc = web_command(paths, port, bind)
    host = public_host(bind)
    log = Path(log) if log is not None else Path(tempfile.gettempdir()) / f"rerun-web-{web}.log"
    proc = _start(cmd, [grpc, web], _reach(bind), log, detach)
    grpc_url = f"rerun+http://{host}:{grpc}/proxy"
    web_url = f"http://{host}:{web}/?url={quote(grpc_url, safe='')}"
    return Viewer("web", grpc_url, web_url, proc, log)


def start_live_viewer(mode: str, port: int | None, bind: str, say) -> Viewer:
    """The viewer ``hillbench run --live[=mode]`` streams to: native, web, or ``auto`` (native
    with a display, else web). ``say`` gets the lines for the user (the URL to open)."""
    if mode == "native" and not has_display():
        raise ViewerError(
            f"--live native: {NO_DISPLAY}; use --live web (the viewer in a browser), or "
            f"--connect URL to stream to a viewer on another machine"
        )
    if mode in ("native", "auto") and has_display():
        try:
            url, proc = spawn_viewer(port=port, bind=bind)
        except ViewerError as err:
            if mode == "native":
                raise ViewerError(f"--live native: {err}; try --live web") from err
            say(f"hillbench: the native viewer did not start ({err}); serving the web viewer")
        else:
            say(f"hillbench: live viewer at {url} (pid {proc.pid})")
            return Viewer("native", url, None, proc, Path(tempfile.gettempdir()))
    elif mode == "auto":
        say(f"hillbench: {NO_DISPLAY}: serving the web viewer instead")
    try:
        viewer = spawn_web_viewer(port=port, bind=bind)
    except ViewerError as err:
        raise ViewerError(
            f"--live: cannot serve the web viewer: {err}; pass --record first without --live, "
            f"or --connect URL to a viewer running elsewhere"
        ) from err
    say(
        f"hillbench: web viewer: open {viewer.web_url}\n"
        f"hillbench: it streams the recorded trials as they run and keeps serving after the "
        f"run (pid {viewer.pid}; stop it with `kill {viewer.pid}`)"
    )
    return viewer


def tunnel_hint(viewer: Viewer) -> str:
    """How to reach a loopback-bound web viewer from another machine over SSH."""
    ports = re.findall(r":(\d+)", f"{viewer.web_url} {viewer.grpc_url}")
    forwards = " ".join(f"-L {p}:127.0.0.1:{p}" for p in dict.fromkeys(ports))
    return f"from another machine: ssh {forwards} THIS_HOST, then open the same URL there"
