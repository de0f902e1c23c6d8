from setuptools import find_packages, setup

package_name = 'panto_estimator'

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
    description='Fading-memory Kalman estimator of the pantograph state (Zhang et al. 2019, Eqs. 13-20).',
    license='Apache-2.0',
    # colcon test runs pytest only when pytest is declared here (shared/notes/ros2-tooling.md, section 2).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'estimator = panto_estimator.estimator_node:main',
            'panto-estimator = panto_estimator.estimator_node:main'
        ],
    },
)
