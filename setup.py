"""ament_python package ``truss_assembly`` (also a plain pip-installable package)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "truss_assembly"
NODES = ["sequencer", "planner", "coordinator", "simulator", "zenoh_bridge", "recorder"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/trusses", glob("config/trusses/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "PyYAML"],
    zip_safe=True,
    maintainer="truss_assembly developers",
    maintainer_email="truss-assembly@example.org",
    description="Multi-robot cooperative assembly planning of large space truss structures",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"truss-cell = {PACKAGE}.cli:main"]
        + [f"{node} = {PACKAGE}.nodes.{node}:main" for node in NODES],
    },
)
