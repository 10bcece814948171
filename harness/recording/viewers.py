"""Viewer processes: the native Rerun viewer, or the web viewer with its gRPC server.

Design notes: docs/design-notes.md, `harness.recording.viewers`.
"""

from __future__ import annotations

import contextlib
import errno
import ipaddress
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from harness.errors import INTERRUPTED, HillbenchError

LOOPBACK = "127.0.0.1"
_WILDCARD = ("0.0.0.0", "::", "")


class ViewerError(HillbenchError):
    """A viewer cannot be started here; the message is one line that names the fix."""


def stop_process(process: subprocess.Popen, timeout: float = 10.0) -> None:
    """Stop ``process`` and every process of its session (it leads one: see :func:`_start`),
    SIGTERM first, then SIGKILL; waits for it."""
    try:
        group = os.getpgid(process.pid)
    except ProcessLookupError:
        group = None
    if group is not None and group != process.pid:
        group = None  # not a group leader: signal the process alone, never our own group

    def signal_all(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if group is not None:
                os.killpg(group, sig)
            else:
                os.kill(process.pid, sig)

    if process.poll() is None:
        signal_all(signal.SIGTERM)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            signal_all(signal.SIGKILL)
            process.wait()
    if group is not None:  # anything the viewer started that outlived it
        signal_all(signal.SIGKILL)


@dataclass
class Viewer:
    """A viewer process hillbench started: ``kind`` is ``"native"`` or ``"web"``; ``log`` its
    log file, in a private folder of its own."""

    kind: str
    grpc_url: str
    web_url: str | None
    process: subprocess.Popen
    log: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    def stop(self) -> None:
        """Stop the viewer, every process of its session, and wait for them; remove its log
        folder when the viewer ran well (tests, ``hillbench view --web`` on Ctrl-C or SIGTERM)."""
        stop_process(self.process)
        if self.log.parent.name.startswith(LOG_PREFIX):
            shutil.rmtree(self.log.parent, ignore_errors=True)


#: The private folders viewer logs go to (``tempfile.mkdtemp``: mode 0700, a fresh name).
LOG_PREFIX = "hillbench-viewer-"


def has_display() -> bool:
    """Whether a native viewer window can open here (macOS and Windows always can)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


NO_DISPLAY = "no display here (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def rerun_executable() -> str:
    """The ``rerun`` binary of this environment: the one rerun-sdk ships in ``rerun_cli``
    (its ``rerun`` script only starts it as a child, which ``kill`` of the script would
    leave running), else the ``rerun`` next to the interpreter, else the one on PATH."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        here = Path(spec.origin).parent
        for binary in (
            here / "Rerun.app" / "Contents" / "MacOS" / "Rerun",
            here / ("rerun.exe" if sys.platform == "win32" else "rerun"),
        ):
            if binary.is_file():
                return str(binary)
    script = Path(sys.executable).with_name("rerun")
    if script.exists():
        return str(script)
    found = shutil.which("rerun")
    if found is None:
        raise ViewerError("the rerun viewer is not installed; pip install rerun-sdk")
    return found


def check_address(bind: str) -> str:
    """``--bind`` as rerun takes it: an IP address (rerun refuses host names)."""
    try:
        return str(ipaddress.ip_address(bind))
    except ValueError:
        raise ViewerError(
            f"--bind {bind}: not an IP address (rerun listens on an IP address only: "
            f"127.0.0.1 for this machine, 0.0.0.0 for every interface)"
        ) from None


def check_port(port: int | None, web: bool = False) -> int | None:
    """``--port`` in range (the web viewer's gRPC proxy takes the next port), or None."""
    if port is None:
        return None
    top = 65534 if web else 65535
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= top:
        extra = " (the web viewer's gRPC proxy listens on PORT+1)" if web else ""
        raise ViewerError(f"--port {port}: expected 1 to {top}{extra}; omit --port for a free one")
    return port


def exposure_warning(bind: str, ports: list[int]) -> str | None:
    """The warning for an address beyond loopback: the viewer has no authentication."""
    if ipaddress.ip_address(bind).is_loopback:
        return None
    where = ", ".join(str(p) for p in ports)
    return (
        f"hillbench: warning: the viewer listens on {bind} (port {where}) without "
        f"authentication: anyone who can reach this machine there can watch it and stream "
        f"data into it; the default --bind 127.0.0.1 keeps it to this machine"
    )


def _socket(host: str) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    s = socket.socket(family, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT is free
    return s


def _claim(host: str, port: int) -> int:
    """Check that ``port`` can be listened on at ``host`` (0: find a free one); return it."""
    try:
        with _socket(host) as s:
            s.bind((host, port))
            return int(s.getsockname()[1])
    except OSError as err:
        if err.errno == errno.EADDRINUSE:
            raise ViewerError(
                f"port {port} on {host} is in use by another program: pick another --port, "
                f"or omit --port for a free one"
            ) from None
        raise ViewerError(
            f"--bind {host}: cannot listen there ({err.strerror or err}); "
            f"is it an address of this machine? (127.0.0.1 is)"
        ) from None


def free_port(host: str = LOOPBACK) -> int:
    """A port free at ``host`` now (the viewer binds it a moment later)."""
    return _claim(host, 0)


def _reach(bind: str) -> str:
    """The address to connect to a server bound to ``bind`` from this machine."""
    if bind in _WILDCARD:
        return LOOPBACK if bind != "::" else "::1"
    return bind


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


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_STAMP = re.compile(r"^\d{4}-\d\d-\d\dT\S+\s+")


def log_reason(log: Path) -> str:
    """Rerun's own reason, from its log: its first error line, else its last warning, else
    its last line (never clap's "For more information, try '--help'")."""
    try:
        text = _ANSI.sub("", log.read_text(errors="replace"))
    except OSError:
        return ""
    lines = [_STAMP.sub("", ln.strip()) for ln in text.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("For more information")]
    errors = [ln for ln in lines if re.match(r"(?i)error\b", ln) or ln.startswith("ERROR")]
    if errors:
        return errors[0]
    warnings = [ln for ln in lines if ln.startswith("WARN")]
    if warnings:
        return warnings[-1]
    return lines[-1] if lines else ""


def _die_with_parent() -> None:  # pragma: no cover - runs in the child, before exec
    """Linux: the viewer gets SIGTERM when the process that started it dies (even by SIGKILL)."""
    import ctypes

    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _start(
    cmd: list[str],
    ports: list[int],
    host: str,
    detach: bool,
    timeout: float = 30.0,
) -> tuple[subprocess.Popen, Path]:
    """Start a viewer in a session of its own (so it and whatever it starts stop together),
    its output in a private log folder; return once every port listens. ``detach``: it keeps
    running when hillbench exits (``--live``), else it dies with hillbench (Linux)."""
    folder = Path(tempfile.mkdtemp(prefix=LOG_PREFIX))
    log = folder / "rerun.log"
    with open(log, "xb") as out:
        proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=None if detach or sys.platform != "linux" else _die_with_parent,
            env={**os.environ, "RERUN_APP_ONLY": "true"},
        )
    try:
        for port in ports:
            wait_for_port(port, timeout=timeout, process=proc, host=host)
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited with code {proc.returncode}")
    except (RuntimeError, KeyboardInterrupt) as err:
        stop_process(proc)
        if isinstance(err, KeyboardInterrupt):
            raise
        reason = log_reason(log)
        raise ViewerError(
            f"{err}: {reason or 'no output'} (rerun {' '.join(cmd[1:3])} ...; log {log})"
        ) from err
    return proc, log


def spawn_viewer(
    port: int | None = None,
    headless: bool = False,
    extra: list[str] | None = None,
    detach: bool = True,
    bind: str = LOOPBACK,
    say=None,
) -> Viewer:
    """Start the native ``rerun`` viewer listening on ``bind``; return it.

    ``rr.spawn`` binds 0.0.0.0, so the viewer is started here with ``--bind``. Without a
    display (and not ``headless``) it cannot open a window: :class:`ViewerError` says so
    before anything is started. ``say`` gets the warning for an address beyond loopback.
    """
    if not headless and not has_display():
        raise ViewerError(f"cannot open the native viewer: {NO_DISPLAY}")
    bind = check_address(bind)
    port = _claim(bind, check_port(port) or 0)
    _warn(exposure_warning(bind, [port]), say)
    cmd = [rerun_executable(), "--bind", bind, "--port", str(port), "--expect-data-soon"]
    if headless:
        cmd.append("--headless")
    cmd.extend(extra or [])
    proc, log = _start(cmd, [port], _reach(bind), detach)
    return Viewer("native", f"rerun+http://{public_host(bind)}:{port}/proxy", None, proc, log)


def _warn(text: str | None, say) -> None:
    if text:
        (say or (lambda t: print(t, file=sys.stderr, flush=True)))(text)


def web_command(
    paths: list[Path] | tuple = (), port: int | None = None, bind: str = LOOPBACK
) -> tuple[list[str], int, int]:
    """The ``rerun --serve-web`` command, the web page's port and the gRPC proxy's port.

    ``port``: the page's port (default: a free one); the gRPC proxy listens on the next port
    when ``port`` is given (so an SSH tunnel forwards ``port`` and ``port + 1``), on a free
    one otherwise. Raises :class:`ViewerError` for an address or port that cannot be used.
    """
    bind = check_address(bind)
    if check_port(port, web=True) is not None:
        web = _claim(bind, port)
        try:
            grpc = _claim(bind, port + 1)
        except ViewerError as err:
            raise ViewerError(
                f"{err} (--port {port}: its gRPC proxy takes port {port + 1})"
            ) from None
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
    if _reach(bind) not in (LOOPBACK, "::1"):  # the proxy answers pages from localhost only
        cmd += ["--cors-allow-origin", f"http://{public_host(bind)}:{web}"]
    return cmd + [str(p) for p in paths], web, grpc


def spawn_web_viewer(
    paths: list[Path] | tuple = (),
    port: int | None = None,
    bind: str = LOOPBACK,
    detach: bool = True,
    say=None,
) -> Viewer:
    """Serve the Rerun web viewer and its gRPC proxy on ``bind``, showing ``paths`` (``.rrd``)
    and whatever is streamed to the proxy; returns once both listen (see :func:`web_command`)."""
    cmd, web, grpc = web_command(paths, port, bind)
    bind = check_address(bind)
    _warn(exposure_warning(bind, [web, grpc]), say)
    host = public_host(bind)
    proc, log = _start(cmd, [grpc, web], _reach(bind), detach)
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
            viewer = spawn_viewer(port=port, bind=bind, say=say)
        except ViewerError as err:
            if mode == "native":
                raise ViewerError(f"--live native: {err}; try --live web") from err
            say(f"hillbench: the native viewer did not start ({err}); serving the web viewer")
        else:
            say(
                f"hillbench: live viewer at {viewer.grpc_url} (pid {viewer.pid}; "
                f"`kill {viewer.pid}` stops it)"
            )
            return viewer
    elif mode == "auto":
        say(f"hillbench: {NO_DISPLAY}: serving the web viewer instead")
    try:
        viewer = spawn_web_viewer(port=port, bind=bind, say=say)
    except ViewerError as err:
        raise ViewerError(
            f"--live: cannot serve the web viewer: {err}; pass --record first without --live, "
            f"or --connect URL to a viewer running elsewhere"
        ) from err
    say(
        f"hillbench: web viewer: open {viewer.web_url}\n"
        f"hillbench: it streams the recorded trials as they run and keeps serving after the "
        f"run (pid {viewer.pid}; `kill {viewer.pid}` stops it)"
    )
    return viewer


def run_attached(viewer_or_cmd) -> int:
    """Wait for a viewer hillbench started for the user (``hillbench view``), or start ``cmd``
    as one; Ctrl-C and SIGTERM stop it and every process of its session. Returns its exit
    status, 130 when stopped."""
    if isinstance(viewer_or_cmd, Viewer):
        process = viewer_or_cmd.process
    else:
        process = subprocess.Popen(
            viewer_or_cmd,
            start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )

    def terminated(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, terminated)
    except ValueError:  # not the main thread
        previous = None
    try:
        return process.wait()
    except KeyboardInterrupt:
        return INTERRUPTED
    finally:
        if isinstance(viewer_or_cmd, Viewer):
            viewer_or_cmd.stop()
        else:
            stop_process(process)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def tunnel_hint(viewer: Viewer) -> str:
    """How to reach a loopback-bound web viewer from another machine over SSH."""
    ports = re.findall(r":(\d+)", f"{viewer.web_url} {viewer.grpc_url}")
    forwards = " ".join(f"-L {p}:127.0.0.1:{p}" for p in dict.fromkeys(ports))
    return f"from another machine: ssh {forwards} THIS_HOST, then open the same URL there"
