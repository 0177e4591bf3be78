"""The scene the robots' own burns keep clear of (core/scene.py; LVLH, m, m/s, s)."""

from __future__ import annotations

import numpy as np
import pytest

from truss_assembly.core.geometry import KeepOuts, SphereKeepOut, plume_hits
from truss_assembly.core.scene import Scene
from truss_assembly.core.spec import RobotSpec

ROBOT = RobotSpec()                       # body 0.5 m, cone 15 deg x 8 m
ORIGIN = np.zeros(3)


def test_eq14_the_exhaust_of_a_burn_must_clear_spheres_struts_and_robots():
    scene = Scene(ROBOT, spheres=[((0.0, 5.0, 0.0), 1.0)])
    scene.set_struts({7: ((4.0, -1.0, 0.0), (4.0, 1.0, 0.0), 0.05)})
    check = scene.checker()
    # a burn along -y fires its exhaust along +y: into the sphere 5 m away
    assert "keep-out sphere" in check.burn(0.0, ORIGIN, [0, -0.01, 0])
    assert check.burn(0.0, ORIGIN, [0, 0.01, 0]) is None
    # the strut is not a keep-out until it is installed
    toward_strut = [-0.01, 0, 0]                                    # exhaust along +x
    assert check.burn(0.0, ORIGIN, toward_strut) is None
    scene.mark_installed(7)
    assert "installed strut" in scene.checker().burn(0.0, ORIGIN, toward_strut)
    # another robot 3 m below (-z): a burn upward fires the exhaust at it
    other = SphereKeepOut.along([0.0], [[0.0, 0.0, -3.0]], ROBOT.radius_m)
    assert "robot" in scene.checker([other]).burn(0.0, ORIGIN, [0, 0, 0.01])
    # a zero plume length turns eq. 14 off, as for the planners
    no_plume = Scene(RobotSpec(plume_length_m=0.0), spheres=[((0.0, 5.0, 0.0), 1.0)])
    assert no_plume.checker().burn(0.0, ORIGIN, [0, -0.01, 0]) is None


def test_margins_widen_the_cone_and_the_gap_for_what_the_robot_does_not_know():
    """A sphere just outside the bare cone (its surface 0.1 m off the cone's edge) is
    refused with a 0.15 m navigation margin, or a 3 deg pointing margin; the bare check
    (as the planners check) lets the burn pass."""
    edge = np.radians(15.0)
    centre = 5.0 * np.array([np.cos(edge + 0.05), np.sin(edge + 0.05), 0.0])
    gap = 5.0 * np.sin(0.05)
    scene = Scene(ROBOT, spheres=[(centre, gap - 0.1)])
    burn = [-0.01, 0.0, 0.0]                                        # exhaust along +x
    assert scene.checker().burn(0.0, ORIGIN, burn) is None
    assert scene.checker(position_margin_m=0.15).burn(0.0, ORIGIN, burn) is not None
    assert scene.checker(cone_margin_rad=np.radians(3.0)).burn(0.0, ORIGIN, burn) is not None
    assert scene.checker(position_margin_m=0.15).burn(0.0, ORIGIN, burn,
                                                      margins=False) is None


def test_a_refused_burn_is_split_into_two_compliant_ones_of_the_same_sum():
    scene = Scene(ROBOT, spheres=[((4.0, 0.0, 0.0), 0.5)])
    check = scene.checker()
    dv = np.array([-0.02, 0.0, 0.0])                                # exhaust at the sphere
    assert check.burn(0.0, ORIGIN, dv) is not None
    parts, why = check.split(0.0, ORIGIN, dv)
    assert len(parts) == 2 and why == ""
    np.testing.assert_allclose(sum(parts), dv, atol=1e-15)
    bodies = KeepOuts.build(spheres=scene.spheres)
    assert not any(plume_hits(ORIGIN, p, 0.0, bodies, ROBOT.plume_half_angle_rad,
                              ROBOT.plume_length_m) for p in parts)
    assert sum(np.linalg.norm(p) for p in parts) < np.linalg.norm(dv) / np.cos(np.pi / 3)
    assert check.split(0.0, ORIGIN, -dv) == ([pytest.approx(-dv)], "")     # fine as it is
    # inside a sphere every exhaust reaches it: no split helps
    parts, why = Scene(ROBOT, spheres=[(ORIGIN, 2.0)]).checker().split(0.0, ORIGIN, dv)
    assert parts is None and "eq. 14" in why


def test_eq13_an_arc_must_not_bring_the_body_into_a_keep_out_or_deeper():
    check = Scene(ROBOT, spheres=[((0.0, 0.0, 0.0), 1.0)]).checker()
    times = np.linspace(0.0, 100.0, 11)
    through = np.c_[np.linspace(-3.0, 3.0, 11), np.zeros(11), np.zeros(11)]
    assert "eq. 13" in check.arc(times, through)
    passing = through + [0.0, 1.6, 0.0]                 # body 0.1 m clear
    assert check.arc(times, passing) is None
    # starting with the body 0.2 m inside: leaving is allowed, going deeper is not
    out = np.c_[np.linspace(1.3, 3.0, 11), np.zeros(11), np.zeros(11)]
    assert check.arc(times, out) is None
    deeper = np.c_[np.linspace(1.3, 1.2, 11), np.zeros(11), np.zeros(11)]
    assert "0.300 m into a keep-out sphere" in check.arc(times, deeper)
    # other robots move: a robot crossing the arc's path later than the arc is fine
    crossing = SphereKeepOut.along([0.0, 100.0, 200.0],
                                   [[9.0, 1.6, 0.0], [9.0, 1.6, 0.0], [0.0, 1.6, 0.0]],
                                   ROBOT.radius_m)
    assert Scene(ROBOT).checker([crossing]).arc(times, passing) is None
    assert "robot" in Scene(ROBOT).checker([crossing]).arc(times + 180.0, passing)


def test_scene_snapshot_restores_the_installed_struts():
    scene = Scene(ROBOT)
    scene.set_struts({1: ((0, 0, 0), (1, 0, 0), 0.05), 2: ((0, 1, 0), (1, 1, 0), 0.05)})
    scene.mark_installed(2)
    copy = Scene(ROBOT)
    copy.restore(scene.snapshot())
    assert copy.installed == [2] and set(copy.struts) == {1, 2}
    where, burn = np.array([0.5, 3.0, 0.0]), [0.0, 0.01, 0.0]   # exhaust along -y, at y = 1
    assert "installed strut" in copy.checker().burn(0.0, where, burn)
    assert Scene(ROBOT).checker().burn(0.0, where, burn) is None
    with pytest.raises(ValueError, match="RobotSpec"):
        Scene(robot="big")
