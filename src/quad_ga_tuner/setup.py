from setuptools import find_packages, setup

package_name = 'quad_ga_tuner'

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
    description='Genetic-algorithm tuner of the backstepping gains, driving the nodes through their parameter services.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'tuner = quad_ga_tuner.tuner:entry',
            'compare = quad_ga_tuner.compare:entry',
            'worker_graph = quad_ga_tuner.worker_graph:main',
        ],
    },
)
