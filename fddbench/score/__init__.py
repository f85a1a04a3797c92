"""Scoring stage: per-run metrics (pure functions), scoring of one run, statistics, summaries, files.

Turns a ``Trial`` and a ``DetectorOutput`` into one ``runs.csv`` row and many rows into summary
rows with intervals. May import ``fddbench.detector``, ``sim`` and ``plant``; never ``detect``,
``study`` or ``cli``.
"""
