# Copyright 2026 curved_deposition contributors
# SPDX-License-Identifier: Apache-2.0
"""Install the curved_deposition ament_python package (library, CLI and ROS nodes)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'curved_deposition'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/urdf', glob('urdf/*')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='curved_deposition maintainers',
    maintainer_email='maintainers@curved-deposition.invalid',
    description='Curved-layer continuous deposition paths for 6-DOF printing robots.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'curved-deposition = curved_deposition.cli:main',
            'planner = curved_deposition.ros.planner_node:main',
            'executor = curved_deposition.ros.executor_node:main',
        ],
    },
)
