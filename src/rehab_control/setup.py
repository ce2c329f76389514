"""ament_python package rehab_control."""

from setuptools import find_packages, setup

package_name = 'rehab_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # Models, configs and songs ship inside the Python package so that editable installs,
    # wheels and colcon install trees all find them next to the code.
    package_data={package_name: ['**/*.xml', '**/*.yaml', '**/*.json', '**/*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rehab-ros maintainers',
    maintainer_email='maintainers@rehab-ros.org',
    description=(
        'Seed controllers, trajectory generators, the supervisor state machine and their nodes.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller_node = rehab_control.nodes.controller_node:main',
            'trajectory_node = rehab_control.nodes.trajectory_node:main',
            'supervisor_node = rehab_control.nodes.supervisor_node:main',
            'fastpath_node = rehab_control.nodes.fastpath_node:main',
            'station_node = rehab_control.nodes.station_node:main',
            'rehab-gains = rehab_control.cli.gains:main',
        ],
    },
)
