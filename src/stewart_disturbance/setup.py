"""Build script of the stewart_disturbance ament_python package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'stewart_disturbance'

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
    description=('Stewart-platform base disturbance generator: waveforms, 6-6 inverse kinematics '
                 'and the disturbance node.'),
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'disturbance = stewart_disturbance.disturbance_node:main',
        ],
    },
)
