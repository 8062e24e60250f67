"""A DDS domain of its own for ``igp-sim bench``: free on this machine, and kept while it runs.

A bench on the domain of other nodes mixes with them: two benches at once share one
``speed`` topic and one stream, each counting the other's samples as gaps, and on domain 0
any stack using ``/speed`` would drive the pump. ``DomainLease`` picks the first domain of a
range that

- no other ``igp-sim bench`` holds: a lock file per domain in the temporary folder,
  ``flock``-ed for as long as the bench runs (released by the kernel if it dies), and
- no DDS participant on this machine uses: the RTPS unicast ports of its first participants
  (7410 + 250 d + 2 i, i = 0..3, the well-known port mapping of DDS-RTPS 2.x) can be bound.

The default range is ROS 2's portable one, 1-101 (0 left to the user's own stack; above 101
the ports of a domain run into Linux's ephemeral range).
"""

from __future__ import annotations

import fcntl
import os
import socket
import tempfile
from pathlib import Path

__all__ = ['DomainLease', 'DomainError', 'parse_domains', 'DEFAULT_DOMAINS', 'domain_in_use']

#: Where ``--domain auto`` looks, in order.
DEFAULT_DOMAINS = range(1, 102)
#: ROS_DOMAIN_ID's valid values.
VALID = range(0, 233)
_PARTICIPANTS_PROBED = 4


class DomainError(ValueError):
    """A ``--domain`` value that is not a domain or range, or no free domain in the range."""


def parse_domains(text: str) -> range:
    """``auto`` (the default range), ``N`` or ``FIRST-LAST`` -> the domains to try in order."""
    text = text.strip().lower()
    if text == 'auto':
        return DEFAULT_DOMAINS
    try:
        first, _, last = text.partition('-')
        low, high = int(first), int(last or first)
    except ValueError:
        raise DomainError(f'--domain {text!r}: expected auto, a domain id N or a range '
                          f'FIRST-LAST, ids {VALID.start}-{VALID.stop - 1}') from None
    if not (low in VALID and high in VALID and low <= high):
        raise DomainError(f'--domain {text!r}: ids must lie in {VALID.start}-{VALID.stop - 1}, '
                          'FIRST <= LAST')
    return range(low, high + 1)


def domain_in_use(domain: int) -> bool:
    """Whether a DDS participant on this machine holds one of the first unicast ports of
    ``domain`` (any interface).
    """
    for index in range(_PARTICIPANTS_PROBED):
        port = 7400 + 250 * domain + 10 + 2 * index
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(('0.0.0.0', port))
            except OSError:
                return True
    return False


class DomainLease:
    """Hold the first free domain of ``domains`` (``domain``) until ``release()``; a domain
    named on its own (a range of one) is used even if busy (the caller asked for it), but
    still locked against other benches.
    """

    def __init__(self, domains: range, lock_dir: str | Path | None = None) -> None:
        self._dir = Path(lock_dir or tempfile.gettempdir())
        self._fd: int | None = None
        self.domain = -1
        self.busy = False  # the one domain named was in use by DDS participants
        for domain in domains:
            fd = self._lock(domain)
            if fd is None:
                continue
            if len(domains) > 1 and domain_in_use(domain):
                os.close(fd)
                continue
            self._fd, self.domain = fd, domain
            self.busy = len(domains) == 1 and domain_in_use(domain)
            return
        span = (f'domain {domains.start}' if len(domains) == 1 else
                f'domains {domains.start}-{domains.stop - 1}')
        raise DomainError(f'no free DDS domain: {span} '
                          f'{"is" if len(domains) == 1 else "are all"} held by other '
                          'benches or DDS participants on this machine; give another '
                          '--domain (N or FIRST-LAST)')

    def _lock(self, domain: int) -> int | None:
        path = self._dir / f'igp_sim_bench_domain_{domain}.lock'
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o666)
        except OSError:  # another user's lock file, or not a file: not ours to take
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        return fd

    def release(self) -> None:
        """Let other benches use the domain (also done by the kernel when the process ends)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
