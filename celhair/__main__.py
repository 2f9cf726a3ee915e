"""``python -m celhair`` is the ``celhair`` command."""

from celhair.cli import main

raise SystemExit(main())
