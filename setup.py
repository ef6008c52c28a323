"""Build script for the ehservo_ros ament_python package."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'ehservo_ros'

# One executable per node, found by `ros2 run ehservo_ros <node>` under lib/ehservo_ros.
NODES = [
    'plant_node',
    'controller_node',
    'command_node',
    'recorder_node',
    'replay_node',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml')),
        (os.path.join('share', PACKAGE, 'config', 'experiments'),
         glob('config/experiments/*.yaml')),
        (os.path.join('share', PACKAGE, 'config', 'experiments', 'seed'),
         glob('config/experiments/seed/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ehservo_ros developers',
    maintainer_email='ehservo@example.com',
    description='Electro-hydraulic rotary servo HIL stack: plant, SMC/PID control, MCAP logs.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            f'{name} = {PACKAGE}.nodes.{name}:main' for name in NODES
        ] + [
            f'ehservo = {PACKAGE}.cli:main',
        ],
    },
)
