"""Rerun recordings of trials: the only package that imports ``rerun`` (lazily, on first use).

A :class:`RecordingPolicy` decides which trials are recorded (``--record none | first | all | N``)
and where the files go; it is small and picklable, so the suite runner sends it to process-pool
and Dask workers, and each worker asks it for a :class:`TrialRecorder` per trial. A trial that is
not recorded gets ``None`` and pays nothing: the trial loop skips every listener call.

Design notes: docs/design-notes.md, `harness.recording`.
"""

from harness.recording.policy import (
    DEFAULT_MAX_CYCLES,
    LIVE_MODES,
    RecordingPolicy,
    check_url,
    parse_mode,
    safe_name,
)
from harness.recording.reading import find_recordings, read_properties
from harness.recording.recorder import (
    PATH_HEIGHT,
    PATH_POINTS_PER_SEGMENT,
    WALL_HEIGHT,
    TrialRecorder,
    plugin_versions,
)
from harness.recording.scene import (
    APPLICATION_ID,
    TIMELINE,
    log_scene,
    open_stream,
    plugin_scene,
)
from harness.recording.style import CostScale, polylines, project
from harness.recording.viewers import (
    Viewer,
    ViewerError,
    free_port,
    has_display,
    rerun_executable,
    spawn_viewer,
    spawn_web_viewer,
    wait_for_port,
)

__all__ = [
    "APPLICATION_ID",
    "PATH_HEIGHT",
    "PATH_POINTS_PER_SEGMENT",
    "WALL_HEIGHT",
    "CostScale",
    "DEFAULT_MAX_CYCLES",
    "LIVE_MODES",
    "TIMELINE",
    "RecordingPolicy",
    "TrialRecorder",
    "Viewer",
    "ViewerError",
    "check_url",
    "find_recordings",
    "free_port",
    "has_display",
    "log_scene",
    "open_stream",
    "parse_mode",
    "plugin_scene",
    "plugin_versions",
    "polylines",
    "project",
    "read_properties",
    "rerun_executable",
    "safe_name",
    "spawn_viewer",
    "spawn_web_viewer",
    "wait_for_port",
]
