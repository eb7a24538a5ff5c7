"""``python -m cavex`` runs the command line."""

from cavex.cli import main

main()
