from glob import glob

from setuptools import find_packages, setup

package_name = "impaired_loco_controller"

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
        ("share/" + package_name + "/config/joy", glob("config/joy/*.yaml")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
        ("share/" + package_name + "/foxglove", glob("foxglove/*.json")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="impaired_loco maintainers",
    maintainer_email="maintainers@impaired-loco.example.org",
    description="Policy, joint status estimator, fault injection and trial recording nodes of the impaired-joint Go1 locomotion stack.",
    license="BSD-3-Clause",
    # Console scripts are added by the engineers who write the nodes.
    entry_points={
        "console_scripts": [
            "policy_node = impaired_loco_controller.policy_node:main",
            "teleop_keyboard = impaired_loco_controller.teleop_keyboard:main",
            "fault_manager = impaired_loco_controller.fault_manager_node:main",
            "trial_recorder = impaired_loco_controller.trial_recorder_node:main",
            "trial_report = impaired_loco_controller.trial_report:main",
            "trial_reindex = impaired_loco_controller.bag_reindex:main",
            "joy_teleop = impaired_loco_controller.joy_teleop_node:main",
            "gamepad_node = impaired_loco_controller.gamepad_node:main",
            "tf_publisher = impaired_loco_controller.tf_publisher_node:main",
        ]
    },
)
