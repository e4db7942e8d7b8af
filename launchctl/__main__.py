"""``python -m launchctl`` runs the ``lvctl`` command line."""

from launchctl.apps.cli import main

raise SystemExit(main())
