"""The ``igp-sim`` command line: thin adapters over the core, the nodes and the recording code."""
