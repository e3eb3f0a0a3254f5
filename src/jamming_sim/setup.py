"""Build script of the ament_python package jamming_sim."""

from setuptools import find_packages, setup

PACKAGE = 'jamming_sim'

setup(
    name=PACKAGE,
    version='1.0.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Jamming grasper maintainers',
    maintainer_email='maintainers@jamming-grasper.org',
    description='Laminar-jamming model library, device emulators and the simulated rig.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            f'design = {PACKAGE}.design_cli:main',
            f'jamming-design = {PACKAGE}.design_cli:main',
            f'emulate = {PACKAGE}.emulators.cli:main',
            f'sim_rig = {PACKAGE}.nodes.sim_rig_node:main',
        ],
    },
)
