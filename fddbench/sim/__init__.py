"""Simulation stage: scenario files, Monte Carlo draws, command profiles, faults and the closed loop.

Turns a scenario TOML into ``RunSpec`` draws and each draw into a ``Trial`` (the observations a
flight computer sees plus the truth). May import ``fddbench.plant`` and ``fddbench.errors`` only;
never ``detect``, ``score``, ``study`` or ``cli``.
"""
