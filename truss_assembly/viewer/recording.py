"""The Rerun side of the view: layout, where the stream goes, and the bag replay.

* :func:`blueprint` -- the layout: the 3-D LVLH view (x radial, y along-track, z normal;
  m) beside the inter-robot distances with the separation limit (m over s of sim time),
  the status, the task list and the event log.
* :func:`open_stream` -- a ``rerun.RecordingStream`` that goes to a ``.rrd`` file
  (``save``), to Rerun's web viewer served on 127.0.0.1 with its gRPC data port on
  loopback too (``web``), or to a spawned native viewer (``spawn``).
* :class:`RerunSink` -- the :data:`~truss_assembly.viewer.scene.Sink` that logs to such a
  stream on the ``sim_time`` timeline (s of sim time, a duration).
* :func:`replay_bag` -- a run's bag, read with the project's reader
  (:class:`truss_assembly.bag.BagDecoder`), through :class:`~truss_assembly.viewer.scene.Scene`.
* :func:`read_rrd` -- what an ``.rrd`` holds per entity (rows, archetypes), read back with
  the SDK (``rerun.chunk.RrdReader``).
"""

from __future__ import annotations

import os
import shutil
import sys
import urllib.parse
from dataclasses import dataclass
from pathlib import Path

from truss_assembly.core.errors import UserError
from truss_assembly.viewer import DEFAULT_WEB_PORT
from truss_assembly.viewer.scene import (
    TIMELINE,
    Scene,
    SceneOptions,
    robot_ids_from_topics,
    robot_path,
)

APPLICATION_ID = "truss_assembly"
# Rows are gathered into chunks for this long (s of wall time) before they are sent. A
# viewer's cost grows with the number of chunks it ingests -- a web viewer on a software
# renderer took minutes for a paper-case replay in Rerun's default 8 ms chunks, well under
# a minute in one chunk per entity -- so a replay sends everything at its end (flush), and
# the live view once a second.
REPLAY_BATCH_S = 60.0
LIVE_BATCH_S = 1.0
EYE_POSITION_M = (11.0, -19.0, 10.0)     # m LVLH: where the 3-D view's camera starts


def blueprint(robots):
    """The view's layout for robot ids ``robots`` (their tracks accumulate up to the time
    cursor: a visible time range from the start to the cursor, with the track's
    visualizer named, as the override then needs)."""
    import rerun as rr
    import rerun.blueprint as rrb

    start, cursor = rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.cursor_relative()
    whole_track = [rrb.VisibleTimeRange(TIMELINE, start=start, end=cursor),
                   rr.LineStrips3D.from_fields().visualizer()]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="world",
                name="LVLH frame: x radial, y along-track, z normal (m)",
                eye_controls=rrb.EyeControls3D(position=EYE_POSITION_M, look_target=(0, -1.5, 0),
                                               eye_up=(0, 0, 1)),
                overrides={robot_path(r, "track"): whole_track for r in robots}),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/distance",
                                   name="inter-robot distance (m) over sim time (s)",
                                   axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(start, cursor))),
                rrb.Tabs(rrb.TextDocumentView(origin="text/status", name="status"),
                         rrb.TextDocumentView(origin="text/tasks", name="tasks")),
                rrb.TextLogView(origin="text/events", name="events"),
                row_shares=[3, 3, 2]),
            column_shares=[3, 2]),
        rrb.TimePanel(state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


class RerunSink:
    """Logs entities to ``stream`` on the ``sim_time`` timeline (module docstring)."""

    def __init__(self, stream):
        self.stream = stream
        self.logged = 0

    def __call__(self, path: str, archetype, time_s: float | None) -> None:
        if time_s is None:
            self.stream.log(path, archetype, static=True)
        else:
            self.stream.set_time(TIMELINE, duration=float(time_s))
            self.stream.log(path, archetype)
        self.logged += 1


@dataclass(frozen=True)
class Target:
    """Where a view goes: ``mode`` ``save`` (``path``), ``web`` (``web_port``, ``grpc_port``
    on 127.0.0.1; 0 = a free port) or ``spawn`` (the native viewer)."""

    mode: str
    path: str = ""
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = 0

    def __post_init__(self):
        if self.mode not in ("save", "web", "spawn"):
            raise ValueError(f"mode must be save, web or spawn, got {self.mode!r}")
        if self.mode == "save" and not self.path:
            raise ValueError("mode save needs a path")
        for name in ("web_port", "grpc_port"):
            port = getattr(self, name)
            if not 0 <= port <= 65535:
                raise ValueError(f"{name} must be in 0..65535, got {port}")


def has_display() -> bool:
    """A native viewer can open a window here (X11/Wayland display, or macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


NO_DISPLAY = ("no display for the native viewer (DISPLAY and WAYLAND_DISPLAY unset): use "
              "--web [--port P] to serve the web viewer on 127.0.0.1, or --save FILE.rrd "
              "to write a file for `rerun FILE.rrd`")


def rerun_executable() -> str:
    """The ``rerun`` viewer of this Python's environment (the wheel's), else on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() else (shutil.which("rerun") or "rerun")


def web_url(web_port: int, grpc_uri: str) -> str:
    """The URL that opens the web viewer on ``web_port`` connected to ``grpc_uri``."""
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(grpc_uri, safe='')}"


def open_stream(target: Target, robots, batch_s: float = REPLAY_BATCH_S,
                recording_id: str | None = None):
    """``(stream, url)``: a RecordingStream sending to ``target`` with :func:`blueprint`;
    ``url`` is the web viewer's URL (mode ``web``) or ''. ``batch_s``: s of wall time the
    stream gathers rows into chunks before it sends them (module constants). Raises
    :class:`UserError` when a port is taken or (``spawn``) there is no display."""
    import rerun as rr

    if target.mode == "spawn" and not has_display():
        raise UserError("view", "display", NO_DISPLAY)
    batching = rr.ChunkBatcherConfig(flush_tick=float(batch_s), flush_num_bytes=256 << 20,
                                     flush_num_rows=1 << 20)
    stream = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id,
                                batcher_config=batching)
    layout = blueprint(robots)
    url = ""
    try:
        if target.mode == "save":
            stream.save(target.path, default_blueprint=layout)
        elif target.mode == "web":
            uri = stream.serve_relay(bind_ip="127.0.0.1", grpc_port=target.grpc_port,
                                     default_blueprint=layout)
            rr.serve_web_viewer(bind_ip="127.0.0.1", web_port=target.web_port,
                                open_browser=False, connect_to=uri)
            url = web_url(target.web_port, uri)
        else:
            stream.spawn(executable_path=rerun_executable(), default_blueprint=layout)
    except RuntimeError as exc:       # a port in use, a viewer that did not start
        raise UserError("view", target.mode, str(exc)) from None
    return stream, url


def scene_options_from_bag(info, **overrides) -> tuple[SceneOptions, str]:
    """``(options, source)`` from the cell config stored in the bag's custom data
    (:data:`truss_assembly.bag.CUSTOM_CELL_CONFIG`); the defaults when it has none."""
    from truss_assembly.bag import CUSTOM_CELL_CONFIG
    from truss_assembly.core.config import cell_config_from_text

    text = info.custom_data.get(CUSTOM_CELL_CONFIG)
    if not text:
        return SceneOptions(**overrides), "defaults (no cell config in the bag)"
    cfg = cell_config_from_text(text, info.path / "metadata.yaml")
    return SceneOptions.from_config(cfg, **overrides), "the cell config stored in the bag"


def replay_bag(bag, sink, options: SceneOptions | None = None, info=None) -> Scene:
    """Feed every message of the run's bag (a bag folder or a run folder holding ``bag/``)
    through a :class:`Scene` logging to ``sink``; returns the scene (its ``counts``).
    ``options`` None: from the bag (:func:`scene_options_from_bag`); ``info``: the bag's
    :func:`truss_assembly.bag.bag_info` when the caller has it."""
    from truss_assembly.bag import BagDecoder, bag_info

    info = info or bag_info(bag)
    if options is None:
        options, _ = scene_options_from_bag(info)
    robots, burns = robot_ids_from_topics(info.topics)
    scene = Scene(sink, options, robots=robots, applied_burns=burns)
    scene.start()
    with BagDecoder(info.path) as decoder:
        for topic, _log_ns, msg in decoder.messages():
            scene.feed(topic, msg)
    scene.finish()
    return scene


def read_rrd(path) -> dict[str, dict]:
    """What an ``.rrd`` file's recording holds, read with the SDK: entity path ->
    ``{"rows": n, "static": bool, "archetypes": set of names}``."""
    import rerun as rr

    out: dict[str, dict] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entry = out.setdefault(chunk.entity_path, {"rows": 0, "static": False,
                                                   "archetypes": set()})
        entry["rows"] += chunk.num_rows
        entry["static"] |= chunk.is_static
        for column in chunk.to_record_batch().schema:
            meta = column.metadata or {}
            name = meta.get(b"rerun:archetype")
            if name:
                entry["archetypes"].add(name.decode())
    return out
