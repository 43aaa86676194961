"""``python -m usvnav.cli``."""

from usvnav.cli import main

raise SystemExit(main())
