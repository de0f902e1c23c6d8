import glob
import os

from setuptools import find_packages, setup


def config_files():
    """The workspace config/ (lines, pantographs, node parameters, layouts) installed under share/."""
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.join(here, '..', '..', 'config')
    entries = {}
    for path in glob.glob(os.path.join(root, '**', '*.*'), recursive=True):
        relative = os.path.relpath(os.path.dirname(path), root)
        target = os.path.normpath(os.path.join('share', 'panto_msgs_py', 'config', relative))
        entries.setdefault(target, []).append(os.path.relpath(path, here))
    return sorted(entries.items())


package_name = 'panto_msgs_py'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        *config_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='panto developers',
    maintainer_email='panto@example.org',
    description='The panto contract: topic names, QoS, message conversion, parameter schemas, pantograph description and MCAP recording.',
    license='Apache-2.0',
    # colcon test runs pytest only when pytest is declared here (shared/notes/ros2-tooling.md, section 2).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            
        ],
    },
)
