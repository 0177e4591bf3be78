"""``truss-cell view RUN_DIR [--web [--port P] [--grpc-port G] | --save FILE.rrd]``: a run's
bag replayed into Rerun.

The bag (``RUN_DIR/bag``, or a bag folder) is read with the project's reader and converted
by :class:`truss_assembly.viewer.scene.Scene` (what is shown: docs/viewer.md) on the
timeline ``sim_time`` (s of sim time); sizes, limits and keep-outs come from the cell
config stored in the bag. Frame: LVLH (x radial, y along-track, z normal), metres.

* ``--web``: serves Rerun's web viewer on http://127.0.0.1:P (default 9090) and the data
  (gRPC) on 127.0.0.1:G (default: a free port) -- loopback only -- prints the URL that
  opens the run, and serves until Ctrl-C.
* ``--save FILE.rrd``: writes the stream to a file (``rerun FILE.rrd`` opens it).
* neither: spawns the native viewer (the ``rerun`` of this environment); without a display
  it says to use ``--web`` or ``--save`` (exit 2).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from truss_assembly.core.errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="replay a run's bag into the Rerun viewer (web, file or native)",
        description="Show a run in Rerun on its sim-time timeline: truss (struts appear as "
        "they are installed), keep-outs, robots with committed and flown tracks, burns and "
        "exhaust cones, inter-robot distances, tasks and status.")
    p.add_argument("run", metavar="RUN_DIR", help="run folder holding bag/, or a bag folder")
    add_target_options(p)
    p.add_argument("--grpc-port", type=int, default=0, metavar="G",
                   help="with --web: port of the data (gRPC) server on 127.0.0.1 "
                        "(default 0: a free port)")
    p.set_defaults(func=handler)


def add_target_options(p) -> None:
    """``--web``, ``--port`` and ``--save`` (shared with ``truss-cell run --view``)."""
    from truss_assembly.viewer import DEFAULT_WEB_PORT

    p.add_argument("--web", action="store_true",
                   help="serve Rerun's web viewer on 127.0.0.1 (see --port)")
    p.add_argument("--port", type=int, default=DEFAULT_WEB_PORT, metavar="P",
                   help=f"with --web: port of the web viewer (default {DEFAULT_WEB_PORT})")
    p.add_argument("--save", type=Path, default=None, metavar="FILE.rrd",
                   help="write the Rerun stream to FILE.rrd instead of showing it")


def target_from_args(args, grpc_port: int = 0):
    """The :class:`~truss_assembly.viewer.recording.Target` of ``--web/--port/--save``;
    raises :class:`UserError` for conflicting or bad values."""
    from truss_assembly.viewer.recording import Target

    if args.web and args.save is not None:
        raise UserError("--web/--save", "options", "choose one: serve the web viewer or "
                        "write a file")
    try:
        if args.save is not None:
            return Target("save", path=str(Path(args.save).resolve()))
        if args.web:
            return Target("web", web_port=int(args.port), grpc_port=int(grpc_port))
        return Target("spawn")
    except ValueError as exc:
        raise UserError("--port/--grpc-port", "value", str(exc)) from None


def _check_save_folder(target) -> None:
    if target.mode == "save" and not Path(target.path).parent.is_dir():
        raise UserError(target.path, "--save", "its folder does not exist")


def handler(args) -> int:
    from truss_assembly.bag import bag_info
    from truss_assembly.viewer.recording import (
        RerunSink,
        open_stream,
        replay_bag,
        scene_options_from_bag,
    )
    from truss_assembly.viewer.scene import robot_ids_from_topics

    target = target_from_args(args, args.grpc_port)
    info = bag_info(args.run)                      # user errors before Rerun starts
    options, source = scene_options_from_bag(info)
    robots, _ = robot_ids_from_topics(info.topics)
    _check_save_folder(target)
    stream, url = open_stream(target, robots)
    sink = RerunSink(stream)
    t0 = time.monotonic()
    scene = replay_bag(info.path, sink, options, info)
    stream.flush()
    n = sum(scene.counts.values())
    print(f"truss-cell view: {n} messages of {info.path} -> {sink.logged} Rerun entries "
          f"in {time.monotonic() - t0:.1f} s (options from {source})", flush=True)
    if target.mode == "save":
        stream.disconnect()
        print(f"saved {target.path} (open it with: rerun {target.path})")
        return 0
    if target.mode == "spawn":
        stream.disconnect()
        return 0
    print(f"web viewer: {url}", flush=True)
    print("serving on 127.0.0.1 until Ctrl-C", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("truss-cell view: stopped", file=sys.stderr)
    finally:
        stream.disconnect()
    return 0


# --------------------------------------------------------------------------- run --view


def add_live_view_options(p) -> None:
    """``truss-cell run``'s ``--view`` with ``--web [--port P]`` / ``--save FILE.rrd``."""
    p.add_argument("--view", action="store_true",
                   help="stream the run live into Rerun (one more node, `viewer`): the web "
                        "viewer with --web, a file with --save FILE.rrd, else the native "
                        "viewer")
    add_target_options(p)


def _free_loopback_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _check_port_free(port: int) -> None:
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            raise UserError("--port", str(port), f"cannot serve on 127.0.0.1 ({exc.strerror})"
                            ) from None


def live_view_params(args) -> dict | None:
    """The ``viewer`` node's parameters for ``truss-cell run --view`` (None without
    ``--view``); checks the options first (:class:`UserError`): ``--web``/``--save`` need
    ``--view``, the web port must be free, the native viewer needs a display."""
    from truss_assembly.viewer.recording import NO_DISPLAY, has_display

    if not args.view:
        if args.web or args.save is not None:
            raise UserError("--web/--save", "options", "only with --view")
        return None
    target = target_from_args(args, grpc_port=_free_loopback_port() if args.web else 0)
    if target.mode == "spawn" and not has_display():
        raise UserError("--view", "display", NO_DISPLAY)
    if target.mode == "web":
        _check_port_free(target.web_port)
    _check_save_folder(target)
    return {"viewer.mode": target.mode, "viewer.save_path": target.path,
            "viewer.web_port": target.web_port, "viewer.grpc_port": target.grpc_port}


def live_view_note(params: dict) -> str:
    """The line ``truss-cell run --view`` prints: where the live view goes."""
    from truss_assembly.viewer.recording import web_url

    mode = params["viewer.mode"]
    if mode == "web":
        uri = f"rerun+http://127.0.0.1:{params['viewer.grpc_port']}/relay"
        return f"live view: {web_url(params['viewer.web_port'], uri)}"
    if mode == "save":
        return f"live view: writing {params['viewer.save_path']}"
    return "live view: native Rerun viewer"
