"""Reach queries: a new movement from primitives (the paper's generalization).

The reacher and its problem, the objective written once, the compiled model, the Ipopt path,
the weight prior, batches of queries and the baselines, one module each; ``Reacher``,
``ReachSettings`` and ``ReachResult`` are served from here as before the room (loaded on use),
with ``HandOrientation`` (an asked end orientation of the hand) and ``AskedClearance`` (a
clearance from obstacles and the robot's own body).
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    reacher: Reacher ReachSettings ReachResult HandOrientation
    clearance: AskedClearance
    prior: WeightPrior StartOffset
    """,
)
