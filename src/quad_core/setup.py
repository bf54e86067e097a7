from setuptools import find_packages, setup

package_name = 'quad_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/fastdds.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Quad control team',
    maintainer_email='dev@example.com',
    description="Shared contract of the stack: state and reference types, rotations, the topics' messages (rclpy conversions and the fast CDR codec), node plumbing and the Fast DDS profile.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [

        ],
    },
)
