"""The layout a recording opens on: World, Control space, Cost per cycle, Events.

The viewer keeps one blueprint per application id, so recordings of different layouts get
different ids (:func:`application_id`): a robot recording and an Eq. 1 recording opened in
one viewer each keep their own views.
"""

from __future__ import annotations

import math

from harness.recording.scene import APPLICATION_ID, TIMELINE
from harness.recording.style import PARALLEL_LIMIT, PARALLEL_WIDTH

#: The world view shows the paths of the last TRAIL cycles (and, above 3 dimensions, the
#: control view the last TRAIL candidates).
TRAIL = 40


def layout_kind(has_world: bool, has_landscape: bool, ndim: int) -> str:
    """What decides the layout: the World view's content and the control view's form."""
    world = "world" if has_world else "landscape" if has_landscape else "plain"
    control = "parallel" if ndim > PARALLEL_LIMIT else f"{ndim}d"
    return f"{world}-{control}"


def application_id(kind: str) -> str:
    return f"{APPLICATION_ID}-{kind}"


def frame_eye(rrb, frame: tuple[float, float, float, float]):
    """A camera that shows the whole ground rectangle ``frame`` from above and in front."""
    xmin, ymin, xmax, ymax = frame
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    span = max(xmax - xmin, ymax - ymin, 1e-3)
    return rrb.EyeControls3D(
        position=(cx, cy - 0.3 * span, 0.42 * span),
        look_target=(cx, cy, 0.0),
        eye_up=(0, 0, 1),
    )


def build(
    *,
    ndim: int,
    world_name: str,
    frame: tuple[float, float, float, float] | None,
    plot_range: tuple[float, float],
    has_landscape: bool,
):
    """The blueprint: World and Cost per cycle on the left, Control space and Events on the
    right."""
    import rerun as rr
    import rerun.blueprint as rrb

    control = _control_view(rr, rrb, ndim)
    world = _world_view(rr, rrb, world_name, frame, has_landscape)
    cost = _cost_view(rr, rrb, plot_range)
    events = _events_view(rrb)
    layout = rrb.Horizontal(
        rrb.Vertical(world, cost, row_shares=[3, 2]),
        rrb.Vertical(control, events, row_shares=[3, 2]),
        column_shares=[3, 2],
    )
    return rrb.Blueprint(
        layout,
        rrb.TimePanel(timeline=TIMELINE, state="expanded"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _history(rr, rrb):
    """Everything up to the time cursor."""
    return rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rr.TimeRangeBoundary.infinite(),
        end=rr.TimeRangeBoundary.cursor_relative(),
    )


def _trail(rr, rrb):
    """The last :data:`TRAIL` cycles up to the time cursor."""
    return rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rr.TimeRangeBoundary.cursor_relative(seq=-TRAIL + 1),
        end=rr.TimeRangeBoundary.cursor_relative(),
    )


def _eye_low(rrb):
    """A camera on the unit square, with a cost height."""
    return rrb.EyeControls3D(
        position=(0.62, -0.5, 1.35), look_target=(0.5, 0.45, 0.05), eye_up=(0, 0, 1)
    )


def _eye_cube(rrb):
    """A camera on the unit cube."""
    return rrb.EyeControls3D(
        position=(1.95, -1.15, 1.6), look_target=(0.5, 0.5, 0.45), eye_up=(0, 0, 1)
    )


def _control_view(rr, rrb, ndim: int):
    """Above :data:`PARALLEL_LIMIT` dimensions, parallel coordinates of the last candidates;
    else the space as points (with the cost as height up to 2-D), every candidate so far."""
    if ndim > PARALLEL_LIMIT:
        trail = _trail(rr, rrb)
        return rrb.Spatial2DView(
            origin="/control",
            name=f"Control space, {ndim}-D: parallel coordinates of the last {TRAIL} candidates",
            overrides={"/control/candidates": trail, "/control/restarts": trail},
            visual_bounds=rrb.VisualBounds2D(
                x_range=(-0.12, PARALLEL_WIDTH + 0.12), y_range=(-0.1, 1.16)
            ),
        )
    axes = (
        "axes " + ", ".join(f"c{j + 1}" for j in range(ndim)) + ", height = cost"
        if ndim <= 2
        else "axes c1, c2, c3"
    )
    history = _history(rr, rrb)
    return rrb.Spatial3DView(
        origin="/control",
        contents=["$origin/**", "/world/landscape"],
        name=f"Control space, {ndim}-D ({axes})",
        overrides={
            "/control/candidates": history,
            "/control/moves": history,
            "/control/restarts": history,
        },
        eye_controls=_eye_low(rrb) if ndim <= 2 else _eye_cube(rrb),
        line_grid=rrb.LineGrid3D(visible=False),
    )


def _world_view(rr, rrb, world_name: str, frame, has_landscape: bool):
    """The plugins' scenes with the last :data:`TRAIL` cycles' paths; the camera on the
    world's ``frame``, else on the landscape's unit square, else the viewer's."""
    if frame is not None:
        eye = frame_eye(rrb, frame)
    elif has_landscape:
        eye = _eye_low(rrb)
    else:
        eye = None
    return rrb.Spatial3DView(
        origin="/world",
        name=world_name,
        overrides={"/world/candidates": _trail(rr, rrb)},
        eye_controls=eye,
        line_grid=rrb.LineGrid3D(visible=False),
    )


def _cost_view(rr, rrb, plot_range: tuple[float, float]):
    """Cost per cycle over the whole run, on ``plot_range`` when it is finite."""
    lo, hi = plot_range
    every = rr.TimeRange(start=rr.TimeRangeBoundary.infinite(), end=rr.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(
        origin="/cost",
        name="Cost per cycle",
        axis_x=rrb.TimeAxis(view_range=every),
        axis_y=rrb.ScalarAxis(range=(lo, hi) if math.isfinite(hi - lo) else None),
        plot_legend=rrb.PlotLegend(corner="RightTop"),
    )


def _events_view(rrb):
    # the cycle is the first word of every message: the viewer's timeline column is too
    # narrow for it at the default size
    return rrb.TextLogView(
        origin="/events",
        name="Events",
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.components.TimelineColumn(TIMELINE, visible=False)],
            text_log_columns=["LogLevel", "Body"],
        ),
    )


def logged(layout):
    """What ``layout`` (a ``rerun.blueprint.Blueprint``) logs to its stream, as
    :class:`~harness.recording.memo.Calls` to log again (its views converted once)."""
    from harness.recording.memo import Calls

    calls = Calls()
    layout.to_blueprint()._log_to_stream(calls)
    return calls


def send(rec, layout) -> None:
    """Send ``layout`` (a ``rerun.blueprint.Blueprint``, or what :func:`logged` made of one)
    with ``rec``, as ``rec.send_blueprint`` does, and then close the stream the layout was
    built in: rerun-sdk 0.46 leaves that stream, and two threads, alive for the life of the
    process, which a worker recording thousands of trials cannot afford."""
    import rerun_bindings
    from rerun.recording_stream import RecordingStream, get_application_id

    from harness.recording.memo import Calls

    calls = layout if isinstance(layout, Calls) else logged(layout)
    stream = RecordingStream._from_native(
        rerun_bindings.new_blueprint(
            application_id=get_application_id(recording=rec),
            make_default=False,
            make_thread_default=False,
            default_enabled=True,
        )
    )
    stream.set_time("blueprint", sequence=0)
    calls.replay(stream)
    memory = stream.memory_recording()
    rerun_bindings.send_blueprint(memory.storage, True, True, recording=rec.to_native())
    stream.disconnect()
