from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_se3'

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
    description="Geometric tracking control on SE(3) (Lee, Leok and McClamroch 2010): a position loop and an attitude loop interchangeable with the study's.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'position = quad_se3:position',
            'attitude = quad_se3:attitude',
        ],
        # The loops this package adds to the graph (quad_core.contract.registered_loops).
        'quad_core.loops': [
            'se3_position = quad_se3.loops:POSITION',
            'se3_attitude = quad_se3.loops:ATTITUDE',
        ],
    },
)
