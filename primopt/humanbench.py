"""The former home of the human leave-one-participant-out benchmark (a shim).

It moved to :mod:`primopt.human.bench`; the names are re-exported here so that
``from primopt.humanbench import ...`` keeps working. New code imports from there.
May use: :mod:`primopt.human.bench` only (re-exports, no code; stays light like it).
"""

from primopt.human.bench import HUMAN_PRIOR_WEIGHT, METHODS, HumanBench, Row, markdown, run

__all__ = ["HUMAN_PRIOR_WEIGHT", "METHODS", "HumanBench", "Row", "markdown", "run"]
