"""Detection stage: the detector registry (entry points, file plugins), contract checks, scaffolds.

Finds, builds and checks detector plugins written against ``fddbench.detector``. May import
``fddbench.detector``, ``fddbench.estimation``, ``score`` (the checks count false alarms as the
scorer does), ``sim`` and ``plant``; never ``study`` or ``cli``.
"""
