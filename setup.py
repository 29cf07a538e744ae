"""ament_python package definition of clutch_twin (DESIGN §2, §4).

Installed the colcon way (``setup.py install --prefix P``) the node executables
land in ``P/lib/clutch_twin/`` where ``ros2 run`` looks; launch files, configs
and programs go to ``P/share/clutch_twin/``.
"""
from __future__ import annotations

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "clutch_twin"

#: DESIGN §4 executables: one console script per node, plus the user's command.
NODE_EXECUTABLES = [
    "solenoid_valve", "clutch_actuator", "drive_motor", "clutch_plant", "powder_brake",
    "torque_speed_sensor", "pressure_sensor", "temperature_sensor", "clamp_load_sensor",
    "load_motor", "accelerometer",
    "controller", "recorder", "replayer", "bench_clock",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    package_data={f"{PACKAGE}.view": ["static/*"]},   # the view's page: no CDN
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.csv")),
        (f"share/{PACKAGE}/config/programs", glob("config/programs/*.yaml")
         + glob("config/programs/*.json")),
        (f"share/{PACKAGE}/config/foxglove", glob("config/foxglove/*.json")),
        (f"share/{PACKAGE}/config/plotjuggler", glob("config/plotjuggler/*.xml")),
        (f"share/{PACKAGE}/config/csv_maps", glob("config/csv_maps/*")),
        (f"share/{PACKAGE}/config/compare", glob("config/compare/*.yaml")),
    ],
    # The ROS 2 client libraries come from the user's ROS 2 install, or from
    # PyPI via the `ros` extra / requirements files: never forced here.
    install_requires=["numpy", "scipy", "rosbags>=0.10", "pyyaml", "matplotlib", "mcap", "tqdm",
                      "asammdf", "plotly", "lz4", 'backports.zstd; python_version < "3.14"',
                      "foxglove-sdk", "numba"],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "test": ["pytest", "mcap", "mcap-ros2-support", "jsonschema", "dask[distributed]", "selenium", "numba"],
        # `sweep`/`fit --scheduler`: Dask as the distributed engine (the default process pool needs none)
        "dask": ["dask[distributed]"],
        # CLUTCH_TWIN_JIT=1: numba kernels of the driveline steppers (pure Python without)
        "jit": ["numba"],
    },
    zip_safe=True,
    maintainer="clutch_twin developers",
    maintainer_email="clutch-twin@example.com",
    description="Digital twin of a wet-clutch test bench (ROS 2 Jazzy).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"{exe} = {PACKAGE}.nodes.{exe}:main" for exe in NODE_EXECUTABLES
        ] + [f"clutch-twin = {PACKAGE}.cli:main"],
    },
)
