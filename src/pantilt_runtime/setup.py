"""Build script of the pantilt_runtime ament_python package."""

from setuptools import find_packages, setup

package_name = 'pantilt_runtime'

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
    maintainer='pantilt maintainers',
    maintainer_email='maintainers@pantilt.dev',
    description='How the pantilt nodes run: a low-latency single-threaded rclpy executor and the shared '
                'node main().',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'container = pantilt_runtime.container:main',
        ],
    },
)
