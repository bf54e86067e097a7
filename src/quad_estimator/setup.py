from glob import glob

from setuptools import find_packages, setup

package_name = 'quad_estimator'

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
    description='Error-state Kalman filter on the IMU and a delayed pose: the state the controllers fly on when the vehicle has sensors.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'estimator = quad_estimator:estimator',
        ],
    },
)
