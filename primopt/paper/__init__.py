"""The paper's outputs: figures, tables, summaries and the demo.

Figs. 2-5 (``report``), Table I (``table1``), database summaries (``summary``) and the
end-to-end demo (``demo``). Import from the modules. May use: nothing (no code).
"""
