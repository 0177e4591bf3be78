"""truss_assembly: cooperative assembly of large space truss structures by free-flying robots.

Two planning levels after Guo, Song, Chen, Shan, "Multi-robots Cooperative Assembly Planning
of Large Space Truss Structures":

* ``truss_assembly.core`` -- pure numpy/scipy: truss model, ant-colony sequencing, relative
  dynamics on an elliptical orbit, impulsive motion planning, coordination, simulation.
  Never imports rclpy.
* ``truss_assembly.nodes`` -- ROS 2 glue, one module per node.

Frame convention used everywhere: the target's LVLH (Hill) frame, x radial outward,
y along-track, z along the orbit angular momentum; SI units; time in seconds since the
target's periapsis passage (simulation time).
"""

__version__ = "0.1.0"
