"""igp_sim's Python dependencies beside ROS 2, and the message for one that is missing.

``SCIENCE`` maps each import name to its requirement (``requirements-science.txt`` lists the
same lines; a test keeps them equal). ``missing_text`` turns a ``ModuleNotFoundError`` of one
of them -- or of ROS 2 itself -- into what to install, for which Python: an executable made by
``colcon build`` runs under the Python that ran colcon (its first line names it), which may
not be the one the scientific stack was installed into.
"""

from __future__ import annotations

import importlib.util
import shlex
import sys

__all__ = ['SCIENCE', 'ROS_PACKAGES', 'missing_text']

#: import name -> pip requirement (requirements-science.txt)
SCIENCE = {
    'numpy': 'numpy>=1.26',
    'scipy': 'scipy>=1.11',
    'matplotlib': 'matplotlib>=3.8',
    'yaml': 'pyyaml>=6',
    'zstandard': 'zstandard>=0.22',
    'lz4': 'lz4>=4.3',
    'numba': 'numba>=0.60',
    'shapely': 'shapely>=2',
    'mcap': 'mcap>=1.2',
    'pyarrow': 'pyarrow>=15',
    'dask': 'dask[distributed]>=2024.1',
    'SALib': 'SALib>=1.4',
    'pymoo': 'pymoo>=0.6',
}
_ALIASES = {'distributed': 'dask'}
#: ROS 2 packages igp_sim imports (from a sourced ROS 2, or the ros-jazzy-* wheels)
ROS_PACKAGES = frozenset({'rclpy', 'std_msgs', 'diagnostic_msgs', 'rosgraph_msgs',
                          'rcl_interfaces', 'std_srvs', 'lifecycle_msgs', 'ament_index_python',
                          'builtin_interfaces', 'rpyutils', 'rosidl_runtime_py'})


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def missing_text(program: str, exc: ModuleNotFoundError,
                 python: str = sys.executable) -> str | None:
    """What to install when ``program`` failed with ``exc``; None if ``exc`` is not about a
    dependency of igp_sim (then it is a bug to be seen as one).
    """
    top = (exc.name or '').split('.')[0]
    top = _ALIASES.get(top, top)
    py = shlex.quote(python)
    version = '.'.join(map(str, sys.version_info[:2]))
    where = (f'{python} (Python {version}), the Python this executable runs under (an executable '
             'made by colcon build runs under the Python that ran colcon build)')
    if top in SCIENCE:
        missing = [req for name, req in SCIENCE.items() if not _installed(name)]
        if SCIENCE[top] not in missing:
            missing.insert(0, SCIENCE[top])
        return (f'{program}: error: the Python package {top} ({SCIENCE[top]}) is not installed '
                f'for {where}. Install what is missing into that Python:\n'
                f'  {py} -m pip install {" ".join(shlex.quote(m) for m in missing)}\n'
                'or all of igp_sim\'s dependencies beside ROS 2: '
                f'{py} -m pip install -r requirements-science.txt (in the igp_sim source '
                'folder); see README.md, "Installing into a ROS 2 workspace"')
    if top in ROS_PACKAGES:
        return (f'{program}: error: the ROS 2 package {top} is not importable from {where}. '
                'Source your ROS 2 Jazzy first (source /opt/ros/jazzy/setup.bash), or install '
                f'the ROS 2 wheels into that Python: {py} -m pip install -r requirements.txt')
    return None
