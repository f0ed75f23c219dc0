from glob import glob

from setuptools import find_packages, setup

package_name = "impaired_loco_recording"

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
    description="Trial recording of the impaired-joint Go1 stack: the trial recorder (rosbag2 MCAP bags), the re-indexer of a bag whose recorder was killed, and the trial report.",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "trial_recorder = impaired_loco_recording.trial_recorder_node:main",
            "trial_report = impaired_loco_recording.trial_report:main",
            "trial_reindex = impaired_loco_recording.bag_reindex:main",
        ]
    },
)
