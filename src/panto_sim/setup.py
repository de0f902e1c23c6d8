from setuptools import find_packages, setup

package_name = 'panto_sim'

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
    description='Finite-element catenary and lumped-mass pantograph plant, noisy sensors, offline runner, recorder and replay for panto.',
    license='Apache-2.0',
    # colcon test runs pytest only when pytest is declared here (shared/notes/ros2-tooling.md, section 2).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant = panto_sim.plant_node:main',
            'panto-plant = panto_sim.plant_node:main',
            'sensors = panto_sim.sensor_node:main',
            'panto-sensors = panto_sim.sensor_node:main',
            'recorder = panto_sim.recorder_node:main',
            'panto-recorder = panto_sim.recorder_node:main',
            'replay = panto_sim.replay_node:main',
            'panto-replay = panto_sim.replay_node:main',
            'panto = panto_sim.workbench.cli:main',
            # the workbench's second entry: the four loop nodes composed in one process (run_sil.sh --deploy composed)
            'panto-graph = panto_sim.workbench.composed_node:main'
        ],
    },
)
