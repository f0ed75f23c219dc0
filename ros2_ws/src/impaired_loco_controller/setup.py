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
        # Where console scripts go (setup.cfg) and `ros2 run` looks.
        ("lib/" + package_name, []),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="impaired_loco maintainers",
    maintainer_email="maintainers@impaired-loco.example.org",
    description="The control loop of the impaired-joint Go1 stack: the policy node (policy, joint status estimator, 50 Hz deadline loop) and the fault manager.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "policy_node = impaired_loco_controller.policy_node:main",
            "fault_manager = impaired_loco_controller.fault_manager_node:main",
        ]
    },
)
