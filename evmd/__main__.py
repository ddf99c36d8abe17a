"""``python -m evmd`` = the ``evmd`` command."""

from .cli import main

main()
