"""ament_python package rehab_sim."""

from setuptools import find_packages, setup

package_name = 'rehab_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # Models, configs and songs ship inside the Python package so that editable installs,
    # wheels and colcon install trees all find them next to the code.
    package_data={package_name: ['**/*.xml', '**/*.yaml', '**/*.json', '**/*.csv',
                                 '**/*.eds']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rehab-ros maintainers',
    maintainer_email='maintainers@rehab-ros.org',
    description=(
        'MuJoCo models of the seed robots, the virtual patient and the simulator node'
        ' (the reference driver).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = rehab_sim.nodes.sim_node:main',
            'canopen_driver_node = rehab_sim.canopen.driver_node:main',
            'emulated_drives = rehab_sim.canopen.emulator:main',
        ],
    },
)
