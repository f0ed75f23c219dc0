from glob import glob

from setuptools import find_packages, setup

package_name = "go1_sim_bridge"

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
    description="MuJoCo simulation of the Unitree Go1 behind the same ROS 2 interface as the real robot.",
    license="BSD-3-Clause",
    # Console scripts are added by the engineers who write the nodes.
    entry_points={"console_scripts": ["sim_bridge_node = go1_sim_bridge.sim_bridge_node:main"]},
)
