"""Build script of the pantilt_vision ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'pantilt_vision'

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
    description='Camera centroid tracker: threshold, negate, image moments and eq. 5 pointing angles.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'tracker = pantilt_vision.tracker_node:main',
        ],
    },
)
