"""Rerun recordings of trials: the only package that imports ``rerun`` (lazily, on first use).

A :class:`RecordingPolicy` decides which trials are recorded (``--record none | first | all | N``)
and where the files go; it is small and picklable, so the suite runner sends it to process-pool
and Dask workers, and each worker asks it for a :class:`TrialRecorder` per trial. A trial that is
not recorded gets ``None`` and pays nothing: the trial loop skips every listener call.

The modules, one seam each:

- ``policy``: which trials, which files, which live viewer (``RecordingPolicy``).
- ``viewers``: the viewer processes, native or web, bound to 127.0.0.1 unless told otherwise.
- ``scene``: the plugins' ``scene()`` (``harness.scene``) as Rerun archetypes, and
  :func:`open_stream`, where every recording starts.
- ``style``: colours, the cost scale, the control-space projections.
- ``columns``: per-cycle rows buffered and sent as columns.
- ``blueprint``: the layout, one application id per kind of layout.
- ``recorder``: :class:`TrialRecorder`, the trial listener that puts them together.
- ``reading``: reading recordings back (``hillbench recordings``, ``hillbench view``).

Another recorder (a closed-loop drive, say) builds on :func:`open_stream`,
:func:`plugin_scene` and :func:`log_scene` and puts its own timelines next to ``cycle``.

What a trial recording holds (timeline ``cycle``; the user guide is ``docs/recordings.md``):
``world/**`` the plugins' scenes, the predicted path of every candidate coloured by cost and the
best path so far, or a heuristic's landscape; ``control/**`` the control space (up to 3
dimensions as points, above 3 in parallel coordinates); ``cost/**`` the candidate cost, the
best so far, one line per target and a marker where each was reached; ``events`` the search
events and a summary; properties ``hillbench`` and ``result``.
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
