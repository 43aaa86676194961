"""``python -m usvnav``: the command line (:func:`usvnav.cli.main`)."""

from usvnav.cli import main

raise SystemExit(main())
