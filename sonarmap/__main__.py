"""``python -m sonarmap``: the command line."""

from sonarmap.cli import main

raise SystemExit(main())
