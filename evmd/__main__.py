"""``python -m evmd`` = the ``evmd`` command."""

from evmd.cli import main

main()
