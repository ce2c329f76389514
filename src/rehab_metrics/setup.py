"""ament_python package rehab_metrics."""

from setuptools import find_packages, setup

package_name = 'rehab_metrics'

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
        'Seed metrics live and offline, MCAP session recording, replay, analysis and reports.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'metrics_node = rehab_metrics.nodes.metrics_node:main',
            'recorder_node = rehab_metrics.nodes.recorder_node:main',
            'replay_node = rehab_metrics.nodes.replay_node:main',
            'rehab-analyze = rehab_metrics.cli.analyze:main',
            'rehab-report = rehab_metrics.cli.report:main',
        ],
    },
)
