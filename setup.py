"""
Packaging for trajgen_ros, an ament_python ROS 2 package that is also a plain pip package.

- ``colcon build`` (ament_python): scripts go to ``<prefix>/lib/trajgen_ros/`` (setup.cfg), the
  package marker, package.xml and the config files to ``<prefix>/share/...``.
- ``pip install .`` / ``pip install -e .``: the same console scripts land in the environment's
  ``bin/``; a non-editable install also puts the data files under ``sys.prefix/share/``.
  ``trajgen_ros.config.config_dir()`` finds the config folder in each of these layouts.
- The ROS 2 Jazzy wheels from PyPI stay in the ``ros`` extra, so a ROS user with Jazzy from
  apt is never forced to take them.
"""

import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "trajgen_ros"
HERE = Path(__file__).resolve().parent
# package.xml is the single source of the version.
VERSION = re.search(r"<version>\s*([^<\s]+)\s*</version>",
                    (HERE / "package.xml").read_text(encoding="utf-8")).group(1)


def _files(pattern):
    """Sorted files matching a glob relative to this folder (paths kept relative)."""
    return sorted(str(Path(p).relative_to(HERE)) for p in glob(str(HERE / pattern)))


setup(
    name=PACKAGE,
    version=VERSION,
    description="Exact trajectories, IMU increments and reference strapdown INS for ROS 2",
    long_description=(HERE / "README.md").read_text(encoding="utf-8")
    if (HERE / "README.md").exists() else "",
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    python_requires=">=3.10",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    # data read by the code itself, inside the package: wheel, editable and colcon installs
    package_data={PACKAGE + ".core.errors": ["presets.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", _files("config/*.yaml")),
        ("share/" + PACKAGE + "/config/scenarios", _files("config/scenarios/*.yaml")),
    ],
    install_requires=[
        "numpy",
        "scipy",
        # compiles the INS's sequential low-rate loop (core.strapdown_kernel); without it
        # the same loop runs as plain Python
        "numba",
        "pyyaml",
        "rosbags>=0.11",
        # the progress bars of the offline commands (generate, montecarlo)
        "tqdm",
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI; not needed (and not wanted) with Jazzy from apt.
        "ros": [
            "ros-jazzy-rclpy",
            "ros-jazzy-common-interfaces",
            "ros-jazzy-rmw-fastrtps-cpp",
            "ros-jazzy-ament-index-python",
        ],
        "test": [
            "pytest",
            "hypothesis",
            "allantools",
            "mpmath",
            "matplotlib",
            "colcon-common-extensions",
            "catkin_pkg",
            # test_packaging builds a wheel without build isolation; setuptools < 70.1
            # (Python 3.11's bundled one) needs the wheel package for bdist_wheel
            "wheel",
            # test_montecarlo runs a campaign on a Dask LocalCluster
            "distributed",
        ],
        # trajgen montecarlo --scheduler ADDRESS: the runs on a Dask distributed cluster
        "cluster": [
            "distributed",
        ],
        "plot": [
            "matplotlib",
        ],
        # the peers of the benchmarks' rows (python -m benchmarks); pyins is not on PyPI:
        # pip install git+https://github.com/nmayorov/pyins
        "bench": [
            "inu",
        ],
    },
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "trajgen = trajgen_ros.apps.cli:main",
            "generator = trajgen_ros.ros.generator:main",
            "ins = trajgen_ros.ros.ins:main",
            "recorder = trajgen_ros.ros.recorder:main",
            "player = trajgen_ros.ros.player:main",
        ],
    },
)
