"""ament_python package ``auv_etc``; also installable with pip into a plain venv."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'auv_etc'

# Runtime dependencies, declared once. rclpy and the standard messages come from
# PyPI wheels here; under colcon on a real ROS 2 install they come from the underlay
# (package.xml), so AUV_ETC_NO_ROS_WHEELS=1 drops them for that build.
import os

ros_wheels = [] if os.environ.get('AUV_ETC_NO_ROS_WHEELS') else [
    'ros-jazzy-rclpy[fastrtps]',
    'ros-jazzy-common-interfaces',
]
install_requires = ros_wheels + [
    'numpy',
    'pyyaml',
    'matplotlib',
    'rosbags>=0.11',
    'mcap',
    'zstandard',
    # design studies (auv_sim.study): the table, the cluster, the progress bar
    'pyarrow',
    'pandas',
    'dask[distributed]',
    'tqdm',
    # the batched engine (auv_sim.batch); the nodes and the scalar engine never import it
    'numba>=0.60',
]

node_scripts = {
    'plant': 'auv_sim.graph.plant_node:main',
    'controller': 'auv_control.controller_node:main',
    'leader_broadcaster': 'auv_formation.broadcaster_node:main',
    'follower_guidance': 'auv_formation.guidance_node:main',
    'acoustic_channel': 'auv_sim.graph.acoustic_channel_node:main',
    'recorder': 'auv_sim.graph.recorder_node:main',
    'replay': 'auv_sim.graph.replay_node:main',
    'discovery_server': 'auv_sim.graph.discovery_server_node:main',
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['auv_sim*', 'auv_control*', 'auv_formation*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob('config/*.yaml') + glob('config/*.xml'))),
        ('share/' + package_name + '/config/ros', sorted(glob('config/ros/*.yaml'))),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=install_requires,
    extras_require={
        'test': ['pytest', 'colcon-common-extensions'],
        # the documentation (make docs): what rosdoc2 builds with
        'doc': ['sphinx', 'myst-parser', 'sphinx-rtd-theme'],
    },
    python_requires='>=3.10',
    zip_safe=True,
    maintainer='auv_etc maintainers',
    maintainer_email='maintainers@auv-etc.invalid',
    description='Event-triggered control of underactuated AUVs and AUV formations on ROS 2 Jazzy',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['auv-etc = auv_sim.cli:main']
        + [f'{name} = {target}' for name, target in node_scripts.items()],
    },
)
