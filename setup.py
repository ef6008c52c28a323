"""Build script for the ehservo_ros ament_python package."""

from glob import glob
import os
import shutil
import sys

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

PACKAGE = 'ehservo_ros'

# One executable per node, found by `ros2 run ehservo_ros <node>` under lib/ehservo_ros.
NODES = [
    'plant_node',
    'controller_node',
    'command_node',
    'recorder_node',
    'replay_node',
]

# The command-line tool, also on the environment's PATH (<prefix>/bin): setup.cfg sends every
# script to lib/ehservo_ros, where `ros2 run` finds the nodes, so it is copied to bin as well.
TOOL = 'ehservo'


def _copy_tool(script_dir, prefix):
    """Copy the generated ``ehservo`` script from ``script_dir`` to ``<prefix>/bin``."""
    source = os.path.join(script_dir, TOOL)
    if not os.path.isfile(source):
        return
    bindir = os.path.join(prefix, 'bin')
    os.makedirs(bindir, exist_ok=True)
    shutil.copy2(source, os.path.join(bindir, TOOL))


class Develop(develop):
    """``pip install -e .`` (the Makefile): the nodes under lib/ehservo_ros, ehservo in bin."""

    def run(self):
        """Install as usual, then put ``ehservo`` on PATH."""
        super().run()
        if not self.uninstall:
            _copy_tool(self.script_dir, self.prefix or sys.prefix)


class Install(install):
    """``setup.py install`` (colcon): the nodes under lib/ehservo_ros, ehservo in bin."""

    def run(self):
        """Install as usual, then put ``ehservo`` on PATH."""
        super().run()
        _copy_tool(self.install_scripts, self.install_base)


setup(
    name=PACKAGE,
    cmdclass={'develop': Develop, 'install': Install},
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
