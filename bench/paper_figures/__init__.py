"""The paper's figures and numbers, reproduced: writes ``paper.md``, ``paper.json`` and PNGs.

Run: ``.venv/bin/python -m bench.paper_figures [--out docs] [--quick]`` (``make figures``;
about two minutes on 2 cores, ``--quick`` a few seconds with shorter runs and fewer shapes).

Abu-Dakka, Saveriano, Peternel, *Learning periodic skills for robotic manipulation: insights on
orientation and impedance*, RAS 180 (2024) 104763. Each figure is rebuilt with the paper's
setting (gains ``alpha_z = 48``, ``beta_z = 12``, ``N = 20`` basis functions, locally weighted
regression with width ``h = 2.5 N``) and, where that differs, at the library's defaults
(``PeriodicDMP(manifold)``: global least squares, ``h = N``). The paper's own synthetic
trajectories are not public: trajectories of the same kind are generated here (seeded), and the
public Riemannian LASA data of ``$RPDMP_SHARED_DATA`` (default ``../shared/data``) are run too.

The table is returned by :func:`run` and written as ``paper.json``: every row has the paper's
number (or None), ours on the paper's setting, ours at the defaults, and the target that row is
held to (the paper's number where it reports one); speed rows carry no target.

matplotlib (the ``figures`` extra) is imported here only; the library and the service never
import it.

One module per figure (``fig2_fig3``, ``fig4`` ... ``fig8``, ``real`` for the recorded
wheelchair propulsion, ``speed``), shared helpers in ``common`` and ``demos``, and one writer
(``writer``: :func:`run` and :func:`main`) that produces the document.
"""

import matplotlib

matplotlib.use("Agg")  # before any figure module imports pyplot

from .writer import main, run

__all__ = ["main", "run"]
