"""``python -m purevfh.cli``: the same as the ``purevfh`` command."""

from .app import main

main()
