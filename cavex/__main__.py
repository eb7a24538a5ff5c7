"""``python -m cavex`` runs the command line (``cavex robot`` starts without typer: see :mod:`cavex.robot_command`)."""

import sys

from cavex.robot_command import run_fast

status = run_fast()
if status is not None:
    sys.exit(status)

from cavex.cli import main  # noqa: E402

main()
