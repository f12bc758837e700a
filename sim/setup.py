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
        # what avr_nodes runs of this package (avr_nodes.simulation), found by entry point: avr_nodes imports
        # nothing of it, and this package.xml's dependency on avr_nodes is the only one between the two
        "avr.simulation": [
            'model_view_renderer = avr_sim.views:ModelViewRenderer',
            'simulator = avr_sim.simulator:Simulator',
            'simulator_arguments = avr_sim.simulator:simulator_arguments',
            'object_set = avr_sim.objects:object_set',
            'simulator_node = avr_sim.sim_node:SimulatorNode',
            'robot_node = avr_sim.robot_node:RobotNode',
        ],
    },
)
