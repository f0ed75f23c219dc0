from glob import glob

from setuptools import find_packages, setup

package_name = "go1_hw_bridge"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # Where console scripts go (setup.cfg) and `ros2 run` looks; created even while there are none yet.
        ("lib/" + package_name, []),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="impaired_loco maintainers",
    maintainer_email="maintainers@impaired-loco.example.org",
    description="ROS 2 bridge to the real Unitree Go1 (low-level UDP, SDK v3.8) or MIT-mode CAN motors, with a "
    "safety layer, and emulators of both.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "hw_bridge_node = go1_hw_bridge.hw_bridge_node:main",
            "go1_emulator = go1_hw_bridge.go1_emulator:main",
            "can_motor_emulator = go1_hw_bridge.can_motor_emulator:main",
            "go1_estop_release = go1_hw_bridge.console:main",
            "go1_hw = go1_hw_bridge.cli:main",
        ]
    },
)
