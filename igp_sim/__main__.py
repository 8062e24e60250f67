"""``python -m igp_sim`` runs the ``igp-sim`` command line."""
from igp_sim.cli.main import main

raise SystemExit(main())
