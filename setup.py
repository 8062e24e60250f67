"""ament_python build of igp_sim (colcon build, or pip install for the pip-only path).

``colcon build`` (``setup.py install``, or ``develop`` with ``--symlink-install``) ends by
compiling the numba integrator into its cache (``igp-sim precompile``), the way an install
byte-compiles ``.pyc`` files, so that the first node start loads compiled code instead of
compiling it: about 90 s once per version of the source on 2 cores, a few seconds when the
cache already holds it. ``IGP_SIM_PRECOMPILE=0`` skips it; without numba (or if it fails) the
build says so and succeeds, and the first start compiles. A wheel build (``pip install``)
stages into a build root and is left alone: ``scripts/bootstrap.sh`` runs the precompile.
"""
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install import install

package_name = 'igp_sim'


def _precompile(path: str) -> None:
    """Run ``igp-sim precompile`` on the igp_sim found at ``path`` (a site-packages or the
    source tree), with the Python of the build; a failure is reported, never fatal."""
    if os.environ.get('IGP_SIM_PRECOMPILE', '1') == '0':
        print('igp_sim: IGP_SIM_PRECOMPILE=0: not compiling the integrator now (the first '
              'start will, or `igp-sim precompile`)', flush=True)
        return
    print('igp_sim: igp-sim precompile: the numba integrator into its cache (about 90 s '
          'on 2 cores once per version of the source, seconds when cached; '
          'IGP_SIM_PRECOMPILE=0 skips it) ...', flush=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (path, os.environ.get('PYTHONPATH', '')) if p))
    done = subprocess.run([sys.executable, '-m', 'igp_sim', 'precompile'], env=env,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          check=False)
    text = (done.stdout.strip() or done.stderr.strip().splitlines()[-1:] or [''])
    print(f'igp_sim: {text if isinstance(text, str) else text[0]}', flush=True)
    if done.returncode != 0:
        print('igp_sim: the integrator was not compiled now; the first start compiles it '
              '(or run `igp-sim precompile`)', flush=True)


class InstallAndCompile(install):
    """``setup.py install`` (colcon build), then the precompile (not when staging a wheel)."""

    def run(self) -> None:
        super().run()
        if not self.root:  # bdist_wheel installs into a staging root: nothing to run yet
            _precompile(self.install_lib)


class DevelopAndCompile(develop):
    """``setup.py develop`` (colcon build --symlink-install), then the precompile."""

    def run(self) -> None:
        super().run()
        if not getattr(self, 'uninstall', False):
            _precompile(os.path.dirname(os.path.abspath(__file__)))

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
    cmdclass={'install': InstallAndCompile, 'develop': DevelopAndCompile},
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
