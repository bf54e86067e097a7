from setuptools import find_packages, setup

package_name = 'quad_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', ['launch/fly.launch.py']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Quad control team',
    maintainer_email='dev@example.com',
    description='Flies the stack: the launcher, the flight record (CSV, MCAP, summary), metrics, plots and recovery of killed runs.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'container = quad_bringup.container:main',
            'fly = quad_bringup.launcher:entry',
            'plot = quad_bringup.plots:main',
            'recover = quad_bringup.recover:main',
        ],
    },
)
