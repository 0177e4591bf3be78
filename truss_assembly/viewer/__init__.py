"""Rerun view of a cell run: ``truss-cell view RUN_DIR`` (replay) and ``truss-cell run --view``
(live).

One converter for both (:class:`truss_assembly.viewer.scene.Scene`): it takes the cell's
messages as decoded from their CDR bytes by ``rosbags`` -- from a run's bag
(:func:`truss_assembly.viewer.recording.replay_bag`) or from the live graph
(:mod:`truss_assembly.nodes.viewer`) -- and logs Rerun entities on the timeline
``sim_time`` (s of simulation time since the target's periapsis passage). Frame and units:
the target's LVLH frame (x radial outward, y along-track, z orbit normal), metres, m/s.

:mod:`truss_assembly.viewer.recording` sets up the Rerun stream (web viewer on 127.0.0.1,
``.rrd`` file or native viewer) and its layout (blueprint); docs/viewer.md describes what
is shown and the live view's drop policy.
"""

DEFAULT_WEB_PORT = 9090      # Rerun's own default web viewer port
