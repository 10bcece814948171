"""``hillbench view [PATH | --latest] [--web]`` and ``hillbench recordings``: open, list them.

``view`` opens the native viewer where there is a display; ``view --web`` serves the web
viewer (127.0.0.1 only unless ``--bind``) and prints the URL to open; without a display and
without ``--web`` it says so in one line and exits with status 2.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from harness.errors import OK, HillbenchError
from harness.paths import RECORDINGS_DIR


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open a Rerun recording in the viewer (default: the newest)")
    p.add_argument("paths", nargs="*", metavar="PATH", help=".rrd files or directories of them")
    p.add_argument("--latest", action="store_true", help="the newest recording under --root")
    p.add_argument(
        "--root", default=str(RECORDINGS_DIR), help="where recordings are (default: %(default)s)"
    )
    p.add_argument(
        "--web",
        action="store_true",
        help="serve the web viewer and print its URL (for a machine without a display)",
    )
    p.add_argument("--port", type=int, help="with --web: the page's port; gRPC uses PORT+1")
    p.add_argument(
        "--bind",
        default="127.0.0.1",
        metavar="ADDRESS",
        help="the address the viewer listens on (default: %(default)s, this machine only)",
    )
    p.add_argument(
        "--print",
        dest="dry_run",
        action="store_true",
        help="print the command that would open the viewer, and do not run it",
    )
    p.set_defaults(func=run_view)


def _resolve(args) -> list[Path]:
    from harness.recording import find_recordings

    if args.paths and args.latest:
        raise HillbenchError("view: give PATH or --latest, not both")
    if not args.paths:
        found = find_recordings(args.root) if Path(args.root).exists() else []
        if not found:
            raise HillbenchError(
                f"view: no recordings under {args.root}/; run a suite first "
                f"(hillbench run records the first trial of every cell and searcher)"
            )
        return found[:1]
    out = []
    for raw in args.paths:
        path = Path(raw)
        if path.is_dir():
            found = find_recordings(path)
            if not found:
                raise HillbenchError(f"view: no .rrd files under {path}")
            out.append(found[0])  # the newest in that directory
        elif path.is_file():
            out.append(path)
        else:
            raise HillbenchError(f"view: {path}: no such file or directory")
    return out


def _check(paths: list[Path]) -> None:
    """A file that is not a recording is an error; a truncated one is said, then opened."""
    from harness.recording.reading import check_recording

    for path in paths:
        _props, problem = check_recording(path)
        if problem is None:
            continue
        if not problem.startswith("truncated"):
            raise HillbenchError(f"view: {path}: {problem}")
        print(
            f"hillbench: {path} is {problem}; the viewer shows it up to its last complete message",
            file=sys.stderr,
            flush=True,
        )


def run_view(args) -> int:
    from harness.recording.viewers import (
        check_address,
        exposure_warning,
        has_display,
        rerun_executable,
        run_attached,
    )

    paths = _resolve(args)
    _check(paths)
    if args.web:
        return _serve_web(args, paths)
    # the viewer also hosts a gRPC server; keep it on this machine unless told
    bind = check_address(args.bind)
    cmd = [rerun_executable(), "--bind", bind, *[str(p) for p in paths]]
    print(" ".join(cmd))
    if args.dry_run:
        return OK
    if not has_display():
        raise HillbenchError(
            f"view: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set): pass --web "
            f"to open it in a browser (served on {args.bind}), or copy {paths[0]} to a machine "
            f"with a display and run `rerun FILE` there"
        )
    warning = exposure_warning(bind, [9876])
    if warning:
        print(warning, file=sys.stderr, flush=True)
    return run_attached(cmd)


def _serve_web(args, paths: list[Path]) -> int:
    from harness.recording.viewers import run_attached, spawn_web_viewer, tunnel_hint, web_command

    if args.dry_run:
        print(" ".join(web_command(paths, args.port, args.bind)[0]))
        return OK
    viewer = spawn_web_viewer(paths, port=args.port, bind=args.bind, detach=False)
    print(f"web viewer: open {viewer.web_url}", flush=True)
    print(
        f"serving {len(paths)} recording(s) on {args.bind} (pid {viewer.pid}); "
        f"{tunnel_hint(viewer)}; Ctrl-C or `kill {os.getpid()}` stops it",
        file=sys.stderr,
        flush=True,
    )
    return run_attached(viewer)
