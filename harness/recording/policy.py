"""Which trials are recorded, where their files go, and which viewer live data streams to."""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

from harness.paths import RECORDINGS_DIR
from harness.recording.drive import DriveRecorder
from harness.recording.guard import DEFAULT_MAX_CYCLES, recording_failure
from harness.recording.recorder import TrialRecorder
from harness.recording.viewers import Viewer, start_live_viewer
from harness.specs import TrialSpec, path_stem

#: How ``--live`` shows the stream: a native window, the web viewer, or pick (native when a
#: display is found, else web).
LIVE_MODES = ("auto", "native", "web")


def safe_name(text: str, limit: int = 80) -> str:
    """A file-system-safe, collision-free stem for a name (:func:`harness.specs.path_stem`)."""
    return path_stem(text, limit)


def parse_mode(mode: str | int) -> int | None:
    """Trials recorded per cell and searcher: 0 for ``none``, None for ``all``, else N."""
    if isinstance(mode, bool):
        raise ValueError(f"--record: expected none, first, all or a number, got {mode!r}")
    if isinstance(mode, int):
        n = mode
    elif isinstance(mode, str) and mode.strip().lower() in ("none", "first", "all"):
        return {"none": 0, "first": 1, "all": None}[mode.strip().lower()]
    elif isinstance(mode, str) and mode.strip().isdigit():
        n = int(mode.strip())
    else:
        raise ValueError(f"--record: expected none, first, all or a number of trials, got {mode!r}")
    if n < 0:
        raise ValueError(f"--record: the number of trials must be >= 0, got {n}")
    return n


def check_url(url: str) -> None:
    if not re.fullmatch(r"rerun(\+https?)?://[^/]+/proxy", url):
        raise ValueError(
            f"--connect: {url!r} is not a viewer URL; expected rerun+http://127.0.0.1:9876/proxy"
        )


class RecordingPolicy:
    """Which trials are recorded, where the files go, and where live data streams to.

    ``mode``: ``"none"``, ``"first"`` (trial 0 of every cell and searcher), ``"all"``, or an
    int N (trials 0 … N-1). ``max_cycles``: per-cycle data is recorded for at most this many
    cycles per trial (0 = no cap). ``live``: False, True (= ``"auto"``), ``"native"`` or
    ``"web"``; :meth:`start` then starts a viewer (a native window, or the web viewer and its
    gRPC server) listening on ``bind`` (127.0.0.1 unless told) and every recorded trial also
    streams to it. ``connect``: stream to a running viewer at this
    ``rerun+http://HOST:PORT/proxy`` URL instead (implies live). Files are always written.
    """

    def __init__(
        self,
        mode: str | int = "first",
        max_cycles: int = DEFAULT_MAX_CYCLES,
        root: str | Path = RECORDINGS_DIR,
        live: bool | str = False,
        connect: str | None = None,
        port: int | None = None,
        bind: str = "127.0.0.1",
    ) -> None:
        self.mode = mode
        self._limit = parse_mode(mode)
        if not isinstance(max_cycles, int) or isinstance(max_cycles, bool) or max_cycles < 0:
            raise ValueError(f"--record-cycles: expected an integer >= 0, got {max_cycles!r}")
        self.max_cycles = max_cycles
        self.root = Path(root)
        if connect is not None:
            check_url(connect)
        self.connect = connect
        if live is True:
            live = "auto"
        if live and live not in LIVE_MODES:
            raise ValueError(f"--live: expected one of {', '.join(LIVE_MODES)}, got {live!r}")
        self.live_mode: str | None = live or None
        self.live = bool(live) or connect is not None
        self.port = port
        self.bind = bind
        self.url: str | None = connect
        self.viewer: Viewer | None = None
        self.failures: list[tuple[str, str]] = []  # driver side: (path, why) not written

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["viewer"] = None  # the viewer process belongs to the driver
        state["failures"] = []
        return state

    def note(self, result: Any) -> None:
        """Driver side, per result: count a recording its worker could not write."""
        failure = recording_failure(result)
        if failure is not None:
            self.failures.append(failure)

    def __repr__(self) -> str:
        return (
            f"RecordingPolicy(mode={self.mode!r}, max_cycles={self.max_cycles}, "
            f"root={str(self.root)!r}, live={self.live_mode!r}, url={self.url!r})"
        )

    @property
    def enabled(self) -> bool:
        return self._limit != 0

    def records(self, spec: TrialSpec) -> bool:
        """Whether this trial is recorded under the policy."""
        return self._limit is None or spec.trial < self._limit

    def path_for(self, spec: TrialSpec) -> Path:
        """``<root>/<suite>/<scenario>/<cell>/<searcher>/trial-<k>.rrd``, names made safe."""
        cell = spec.cell
        return (
            self.root
            / safe_name(cell.suite)
            / safe_name(cell.scenario)
            / safe_name(cell.label)
            / safe_name(spec.searcher.label)
            / f"trial-{spec.trial}.rrd"
        )

    def start(self, say=None) -> None:
        """Driver side, once before the trials: start the live viewer if one is wanted.

        Raises :class:`harness.recording.viewers.ViewerError` (a one-line message naming the
        fix) when no viewer can be started.
        """
        if not self.enabled or not self.live or self.url is not None:
            return
        say = say or (lambda text: print(text, file=sys.stderr))
        self.viewer = start_live_viewer(self.live_mode or "auto", self.port, self.bind, say)
        self.url = self.viewer.grpc_url

    def live_note(self, specs: list[TrialSpec], suites: list[str]) -> str | None:
        """Why nothing will stream live when no trial to run (``specs``) is recorded: every
        recorded trial is already stored, so the viewer would stay empty. None otherwise."""
        if not self.live or any(self.records(s) for s in specs):
            return None
        where = [self.root / safe_name(name) for name in suites]
        shown = where[0] if len(where) == 1 else self.root
        why = (
            "every recorded trial of this suite is already stored (resumed), so none runs"
            if not specs
            else f"none of the {len(specs)} trials to run is recorded (--record {self.mode})"
        )
        return (
            f"hillbench: --live: nothing to stream: {why}; the stored recordings are under "
            f"{shown}/ (`hillbench view --web {shown}` opens the newest; --db elsewhere runs "
            f"the suite afresh)"
        )

    def listener_for(self, spec: TrialSpec, identity: str) -> TrialRecorder | None:
        """The recorder for one trial (in the worker process), or None when it is not recorded."""
        if not self.records(spec):
            return None
        if self.live and self.url is None:
            raise RuntimeError(
                "RecordingPolicy(live=True): call start() in the driver before the trials, "
                "so the workers know the viewer's URL"
            )
        if spec.cell.closed_loop is not None:  # a receding-horizon drive has its own layout
            return DriveRecorder(
                self.path_for(spec),
                identity,
                max_cycles=self.max_cycles,
                url=self.url if self.live else None,
            )
        return TrialRecorder(
            self.path_for(spec),
            identity,
            max_cycles=self.max_cycles,
            url=self.url if self.live else None,
        )

    def close(self) -> None:
        """Driver side, after the trials. A native viewer keeps running for the user; a web
        viewer is served by a process of its own that keeps running too (its URL was printed)."""
        self.viewer = None
