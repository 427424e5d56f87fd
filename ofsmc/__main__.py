"""``python -m ofsmc`` runs the command line."""

from ofsmc.cli import run_console

run_console()
