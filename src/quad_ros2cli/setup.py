from setuptools import find_packages, setup

package_name = 'quad_ros2cli'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Quad control team',
    maintainer_email='dev@example.com',
    description='A subset of ros2cli (run, topic, param, node, service, pkg, interface) for installs from PyPI wheels that have no ros2cli; a ROS install leaves it out.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [

        ],
    },
)
