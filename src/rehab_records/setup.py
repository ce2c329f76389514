"""ament_python package rehab_records."""

from setuptools import find_packages, setup

package_name = 'rehab_records'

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
        'Patient records across sessions: pseudonymous store (SQLite / PostgreSQL), progress '
        'reports, adaptation state carried over, FHIR R4 and CSV export.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rehab-records = rehab_records.cli.records:main',
            'rehab-progress = rehab_records.cli.progress:main',
        ],
    },
)
