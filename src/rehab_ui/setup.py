"""ament_python package rehab_ui."""

from setuptools import find_packages, setup

package_name = 'rehab_ui'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # The pages and scripts the node serves travel inside the Python package, so editable
    # installs, wheels and colcon install trees all find them next to the code.
    package_data={package_name: ['web/*.html', 'web/*.js', 'web/*.css']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'aiohttp'],
    zip_safe=False,
    maintainer='rehab-ros maintainers',
    maintainer_email='maintainers@rehab-ros.org',
    description=(
        "The patient's display and the therapist's console of one station (HTTP + "
        'WebSocket from the ui_node process).'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ui_node = rehab_ui.nodes.ui_node:main',
        ],
    },
)
