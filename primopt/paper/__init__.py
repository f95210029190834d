"""The paper's outputs: Figs. 2-5, Table I, database summaries, the end-to-end demo.

Modules: ``report``, ``table1``, ``summary``, ``demo``. Its public names,
below, are loaded from their modules on first use.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__ = lazy_names(
    __name__,
    {
        "analyse": "primopt.paper.report",
        "draw_figures": "primopt.paper.report",
        "summarize": "primopt.paper.summary",
        "run_demo": "primopt.paper.demo",
    },
)
