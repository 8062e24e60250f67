"""ament_python build of igp_sim (colcon build, or pip install for the pip-only path)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'igp_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['nodes/*.xml']},  # Fast DDS reads it from a real file
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'matplotlib', 'mcap', 'zstandard',
                      'lz4', 'numba>=0.60', 'shapely>=2', 'pyarrow', 'dask[distributed]',
                      'SALib>=1.4', 'pymoo>=0.6'],
    # colcon test runs pytest only for a package that declares it a test dependency (else
    # it falls back to unittest, which finds none of these tests): `extras_require['test']`
    extras_require={'test': ['pytest']},
    zip_safe=False,
    maintainer='igp_sim developers',
    maintainer_email='igp-sim@example.org',
    description='Trapped-oil pressure of an involute internal gear pump as a ROS 2 sensor stream.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            # igp_sim.entry_points: each runs its node's main(), and names what to install
            # (for which Python) if a dependency is missing
            'igp-sim = igp_sim.entry_points:igp_sim',
            'pump_node = igp_sim.entry_points:pump_node',
            'managed_pump_node = igp_sim.entry_points:managed_pump_node',
            'recorder_node = igp_sim.entry_points:recorder_node',
            'replay_node = igp_sim.entry_points:replay_node',
            'pressure_controller = igp_sim.entry_points:pressure_controller',
        ],
    },
)
