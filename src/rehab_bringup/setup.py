"""ament_python package rehab_bringup."""

import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'rehab_bringup'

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
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rehab-ros maintainers',
    maintainer_email='maintainers@rehab-ros.org',
    description=(
        'Configurations, protocols, launch files and the session runner.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rehab-session = rehab_bringup.session:main',
            'rehab-station = rehab_bringup.station:main',
        ],
    },
)
