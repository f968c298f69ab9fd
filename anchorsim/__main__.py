"""``python -m anchorsim``: the command line."""

from .cli import main

raise SystemExit(main())
