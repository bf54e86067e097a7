from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_pid'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Quad control team',
    maintainer_email='dev@example.com',
    description="PX4-style cascaded PID control: a position loop and an attitude loop interchangeable with the study's.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'position = quad_pid:position',
            'attitude = quad_pid:attitude',
        ],
        # The loops this package adds to the graph (quad_core.contract.registered_loops).
        'quad_core.loops': [
            'pid_position = quad_pid.loops:POSITION',
            'pid_attitude = quad_pid.loops:ATTITUDE',
        ],
    },
)
