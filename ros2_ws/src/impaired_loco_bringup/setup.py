from glob import glob

from setuptools import find_packages, setup

package_name = "impaired_loco_bringup"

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
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/rviz", glob("rviz/*.rviz")),
        ("share/" + package_name + "/foxglove", glob("foxglove/*.json")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="impaired_loco maintainers",
    maintainer_email="maintainers@impaired-loco.example.org",
    description="Bring-up of the impaired-joint Go1 stack: the launch files, the project CLI for the pip world, the demo, the process launcher and graph client they share, and the TF publisher; its tests run the nodes of several packages together.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "tf_publisher = impaired_loco_bringup.tf_publisher_node:main",
        ]
    },
)
