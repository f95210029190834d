"""Balance of a standing humanoid: the support polygon of its feet, the CoM rows, the check.

The feet's support polygon on the ground, the whole robot's centre of mass inside it as
rows of the optimal-control problem and of the reach, and the check of a movement by
pinocchio on the full model (the CoM's and the zero-moment point's margins), one module each.
May use: :mod:`primopt.lazy`.
"""

from primopt.lazy import lazy_names

__getattr__, __dir__, __all__ = lazy_names(
    __name__,
    """
    support: SupportPolygon support_polygon
    rows: BalanceRows
    check: BalanceReport balance_report
    """,
)
