"""Study stage: campaigns (serial, processes, Dask), compare, sweeps, calibration, leaderboard, plots.

Orchestrates the stages below it over many runs and contenders. May import every stage
(``score``, ``detect``, ``sim``, ``plant``); only ``cli`` imports it.
"""
