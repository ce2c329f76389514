"""ament_python package rehab_study."""

from setuptools import find_packages, setup

package_name = 'rehab_study'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rehab-ros maintainers',
    maintainer_email='maintainers@rehab-ros.org',
    description=(
        'Virtual clinical studies: many virtual subjects of a protocol through the in-process '
        'loop on Dask distributed, population distributions, effect sizes with bootstrap '
        'intervals, the protocol verdicts on the population and an HTML study report.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rehab-study = rehab_study.cli:main',
        ],
    },
)
