"""The default weights of the reach objective's prior term, per use.

No imports: the CLI's parsers read these defaults without loading numpy or the solvers
(``primopt --help`` stays fast). How each was chosen, with its numbers, is in
``docs/benchmarks.md``.
May use: nothing.
"""

#: Default prior weights per objective (m for ``paper``, m^2 for ``squared``), chosen on
#: held-out paper-protocol tasks against their energy-optimal movements (docs/benchmarks.md).
PRIOR_WEIGHTS = {"paper": 1e-2, "squared": 1e-4}
#: Prior weight of the human-like reach (m, the paper objective's unit): with the prior
#: movement's hand path as reference, on recorded human primitives (``primopt reach`` and
#: the ``human`` method of ``primopt bench human``; chosen in docs/benchmarks.md).
HUMAN_PRIOR_WEIGHT = 0.1
#: Share of the prior movement's bow (its hand path's departure from its minimum-jerk chord)
#: that the human-like reach's reference keeps, on recorded human primitives whose source
#: databases cannot be read (with them, ``primopt reach`` bows it as people bow at the
#: reach's distance, :mod:`primopt.reach.bow`): the ratio of the recorded people's measured
#: fingertip bow to their angles' bow on the calibrated models (measured in
#: docs/benchmarks.md).
HUMAN_REFERENCE_BOW = 0.75
#: Default clearance of the arm from obstacles and from its own body, m (``--clearance``).
CLEARANCE_M = 0.02
