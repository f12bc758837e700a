"""ament_python package avr_nodes. Built with colcon; see the repository README."""
import glob
import os

from setuptools import find_packages, setup

PACKAGE = "avr_nodes"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
        (os.path.join('share', PACKAGE, 'config'), sorted(glob.glob('config/*.yaml'))),
        (os.path.join('share', PACKAGE, 'config', 'arms'), sorted(glob.glob('config/arms/*.yaml'))),
        (os.path.join('share', PACKAGE, 'config', 'view_sets'), sorted(glob.glob('config/view_sets/*.yaml'))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="avr maintainers",
    maintainer_email="avr-maintainers@example.org",
    description='Active viewpoint selection for object recognition (Deinzer et al.): the ROS-free recognition and planning core and the rclpy nodes that run it.',
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'planner = avr_nodes.nodes.planner:main',
            'feature_extractor = avr_nodes.nodes.feature_extractor:main',
            'belief_fusion = avr_nodes.nodes.belief_fusion:main',
            'viewpoint_policy = avr_nodes.nodes.viewpoint_policy:main',
            'termination = avr_nodes.nodes.termination:main',
            'viewpoint_driver = avr_nodes.nodes.viewpoint_driver:main',
            'replay = avr_nodes.bags.replay:main',
            'experiment = avr_nodes.experiments.cli:main',
            'teach = avr_nodes.teach.teach:main',
            'build_model = avr_nodes.teach.build_model:main',
            'reach = avr_nodes.reach_cli:main',
            'view_set_camera = avr_nodes.nodes.view_set_camera:main',
        ],
    },
)
