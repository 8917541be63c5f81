"""``python -m bench.paper_figures [--out docs] [--quick]``: see the package's docstring."""

from .writer import main

raise SystemExit(main())
