from glob import glob

from setuptools import find_packages, setup

package_name = 'tyre_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/tyres', glob('config/tyres/*.tir')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='tyre_ros developers',
    maintainer_email='tyre_ros@example.com',
    description='Physical brush and Magic Formula tyre models for ROS 2',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tyre_node = tyre_ros.node.main:main',
            'tyre-ros = tyre_ros.cli:main',
        ],
    },
)
