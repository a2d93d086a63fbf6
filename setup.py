# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""ament_python package setup of pam_actuator (colcon build or pip install)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'pam_actuator'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
        ('share/' + PACKAGE + '/scenarios', sorted(glob('scenarios/*.yaml'))),
        ('share/' + PACKAGE + '/robots', sorted(glob('robots/*.yaml'))),
    ],
    install_requires=[
        'setuptools',
        'numpy>=1.26',
        'scipy>=1.11',
        'PyYAML>=6.0',
        'matplotlib>=3.6',
        'rosbags>=0.10',
        'mcap>=1.1',
        'tqdm>=4.60',
        'cobs>=1.2',
        'crc>=7.0',
        'pyserial>=3.5',
        'ruamel.yaml>=0.17',
    ],
    python_requires='>=3.10',
    zip_safe=True,
    maintainer='pam_actuator maintainers',
    maintainer_email='maintainers@pam-actuator.org',
    description='Torque and variable stiffness control of antagonistic pneumatic muscles',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'hardware_interface = pam_actuator.nodes.hardware_interface:main',
            'force_controller = pam_actuator.nodes.force_controller:main',
            'allocator = pam_actuator.nodes.allocator:main',
            'robot_interface = pam_actuator.nodes.robot_interface:main',
            'composition = pam_actuator.nodes.composition:main',
            'pam-actuator = pam_actuator.cli:main',
        ],
    },
)
