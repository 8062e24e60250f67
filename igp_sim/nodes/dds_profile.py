"""The nodes' Fast DDS profile (``fastdds_writer.xml``): NACK suppression 5 ms; and with
discovery on this machine only, transports on loopback only (``fastdds_loopback.xml``).

Fast DDS reads its XML profiles once, when the process creates its first participant, from
``FASTRTPS_DEFAULT_PROFILES_FILE`` (else ``DEFAULT_FASTRTPS_PROFILES.xml`` in the working
directory). ``use_writer_profile`` points that variable at igp_sim's profile before
``rclpy.init`` unless the user has configured Fast DDS themselves (either variable set, or
that file present), uses another middleware, or sets ``IGP_SIM_FASTDDS_PROFILE=0``: a user's
configuration always wins. See docs/pump_node.md ("Middleware").

With ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (or the older ``ROS_LOCALHOST_ONLY=1``)
discovery asks only 127.0.0.1, but Fast DDS would still listen on every interface; the
profile used then (``LOOPBACK_PROFILE``) also gives the node's participant only shared memory
and UDP on 127.0.0.1, so no port of the node is open on another interface.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

#: The profile shipped with the package.
PROFILE = Path(__file__).resolve().with_name('fastdds_writer.xml')
#: The same writer profile, and transports on the loopback interface only.
LOOPBACK_PROFILE = Path(__file__).resolve().with_name('fastdds_loopback.xml')
#: Set to 0 to leave Fast DDS at its defaults.
SWITCH = 'IGP_SIM_FASTDDS_PROFILE'
_FILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
_CWD_FILE = 'DEFAULT_FASTRTPS_PROFILES.xml'


def use_writer_profile(environ: MutableMapping[str, str] | None = None,
                       cwd: str | None = None) -> str:
    """Point Fast DDS at ``PROFILE`` unless something else configures it; what was done, a
    sentence for the log. Call before ``rclpy.init``.
    """
    environ = os.environ if environ is None else environ
    if environ.get(SWITCH, '1') == '0':
        return f'Fast DDS at its defaults ({SWITCH}=0)'
    rmw = environ.get('RMW_IMPLEMENTATION') or 'rmw_fastrtps_cpp'
    if not rmw.startswith('rmw_fastrtps'):
        return f'no Fast DDS profile: the middleware is {rmw}'
    for name in _FILE_VARIABLES:
        if environ.get(name):
            return f'Fast DDS profiles from {name}={environ[name]} (not igp_sim\'s)'
    local = Path(cwd or os.getcwd()) / _CWD_FILE
    if local.exists():
        return f'Fast DDS profiles from {local} (not igp_sim\'s)'
    if local_only(environ):
        environ[_FILE_VARIABLES[0]] = str(LOOPBACK_PROFILE)
        return (f'Fast DDS writer profile {LOOPBACK_PROFILE} (NACK suppression 5 ms; transports: '
                'shared memory and UDP on 127.0.0.1 only, as discovery is LOCALHOST)')
    environ[_FILE_VARIABLES[0]] = str(PROFILE)
    return f'Fast DDS writer profile {PROFILE} (NACK suppression 5 ms)'


def local_only(environ: MutableMapping[str, str]) -> bool:
    """Whether ROS 2 discovery is kept on this machine."""
    return (environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() == 'LOCALHOST'
            or environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1')
