from setuptools import find_packages, setup

package_name = 'panto_controller'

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
    maintainer='panto developers',
    maintainer_email='panto@example.org',
    description='Multi-objective H-infinity state-feedback controller by LMIs with thresholded actuation (Zhang et al. 2019, Eqs. 8-12, 21-25).',
    license='Apache-2.0',
    # colcon test runs pytest only when pytest is declared here (shared/notes/ros2-tooling.md, section 2).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'controller = panto_controller.controller_node:main',
            'panto-controller = panto_controller.controller_node:main'
        ],
    },
)
