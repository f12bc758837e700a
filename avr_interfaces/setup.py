"""ament_python package avr_interfaces. Built with colcon; see the repository README."""
import os

from setuptools import find_packages, setup

PACKAGE = "avr_interfaces"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["fastdds_profiles.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="avr maintainers",
    maintainer_email="avr-maintainers@example.org",
    description='The graph contract of avr: topic names, QoS profiles, frames and every conversion between avr core types and standard ROS 2 messages.',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [

        ],
    },
)
