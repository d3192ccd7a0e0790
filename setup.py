"""ament_python package: `colcon build` and plain `pip install .` both work."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "kick_ros"

ROS_WHEELS = [
    "ros-rclpy==7.1.6",
    "ros-rmw-fastrtps-cpp",
    "ros-std-msgs",
    "ros-sensor-msgs",
    "ros-geometry-msgs",
    "ros-trajectory-msgs",
    "ros-diagnostic-msgs",
    "ros-std-srvs",
    "ros-rosgraph-msgs",
    "ros-visualization-msgs",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={PACKAGE: ["data/*.yaml", "data/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    python_requires=">=3.10",
    install_requires=["numpy>=1.24", "scipy>=1.10", "numba>=0.58", "PyYAML>=6", "tqdm>=4.60"],
    extras_require={
        "ros": ROS_WHEELS,
        "bag": ["mcap>=1.1", "rosbags>=0.10"],
        "plot": ["matplotlib>=3.7"],
        "opt": ["cma>=3.3"],
        "dist": ["dask[distributed]>=2024.1"],
        "test": ["pytest>=7", "hypothesis>=6", "colcon-core", "colcon-ros", "colcon-python-setup-py",
                 "urdf-parser-py>=0.0.4",
                 # the second, independent decoder the bag tests read bags back with
                 "mcap-ros2-support>=0.5"],
        # the motor bridge and the emulated rig (udp_multicast needs msgpack)
        "hw": ["python-can>=4.2", "msgpack>=1.0"],
    },
    zip_safe=True,
    maintainer="kick_ros developers",
    maintainer_email="kick-ros@example.org",
    description="Impact kicks of a four-link leg: simulation, optimisation and a ROS 2 node stack.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "kick = kick_ros.cli.main:main",
            "sim_node = kick_ros.nodes.sim_node:main",
            "optimizer = kick_ros.nodes.optimizer_node:main",
            "playback = kick_ros.nodes.playback_node:main",
            "bringup = kick_ros.nodes.bringup:main",
            "monitor = kick_ros.nodes.monitor_node:main",
            "recorder = kick_ros.nodes.recorder_node:main",
            "motor_bridge = kick_ros.nodes.motor_bridge:main",
            "emulated_rig = kick_ros.hardware.rig:main",
        ],
        # the emulated rig's bus between processes (kick_ros/hardware/loopback_bus.py)
        "can.interface": [
            "kick_loopback = kick_ros.hardware.loopback_bus:LoopbackBus",
        ],
    },
)
