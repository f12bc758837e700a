"""ament_python package avr_sim. Built with colcon; see the repository README."""
import os

from setuptools import find_packages, setup

PACKAGE = "avr_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["object_sets/*.yaml"]},  # the built-in object sets (avr_sim.objects)
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="avr maintainers",
    maintainer_email="avr-maintainers@example.org",
    description='pybullet simulation for avr: a Franka Panda carries the camera on a hemisphere around an object, with Gaussian motion noise.',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'simulator = avr_sim.sim_node:main',
            'robot = avr_sim.robot_node:main',
        ],
    },
)
