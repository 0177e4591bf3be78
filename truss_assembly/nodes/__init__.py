"""ROS 2 nodes: thin wrappers that convert messages and call :mod:`truss_assembly.core`."""
