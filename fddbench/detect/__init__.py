"""Detection stage: the detector registry (entry points, file plugins), contract checks, scaffolds.

Finds, builds and checks detector plugins written against ``fddbench.detector``. May import
``fddbench.detector``, ``fddbench.estimation``, ``sim`` and ``plant``; never ``score``, ``study``
or ``cli``.
"""
