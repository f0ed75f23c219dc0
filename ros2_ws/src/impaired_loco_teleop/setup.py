from glob import glob

from setuptools import find_packages, setup

package_name = "impaired_loco_teleop"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # Where console scripts go (setup.cfg) and `ros2 run` looks.
        ("lib/" + package_name, []),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/joy", glob("config/joy/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="impaired_loco maintainers",
    maintainer_email="maintainers@impaired-loco.example.org",
    description="Driving the impaired-joint Go1 stack: keyboard teleop, joystick teleop (/joy to /cmd_vel with deadman and chords, one mapping per controller) and an evdev gamepad driver for the pip world.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "teleop_keyboard = impaired_loco_teleop.teleop_keyboard:main",
            "joy_teleop = impaired_loco_teleop.joy_teleop_node:main",
            "gamepad_node = impaired_loco_teleop.gamepad_node:main",
        ]
    },
)
