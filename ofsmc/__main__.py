"""``python -m ofsmc`` runs the command line."""

from ofsmc.cli import main

raise SystemExit(main())
