"""Build script of the pantilt_control ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'pantilt_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pantilt maintainers',
    maintainer_email='maintainers@pantilt.dev',
    description=(
        'Adaptive sliding control (eqs. 6-25) and feedback AVC with filtered-x LMS (eqs. 26-27) '
        'for the pan/tilt platform.'
    ),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'controller = pantilt_control.controller_node:main',
            'identify = pantilt_control.identify_node:main',
        ],
    },
)
