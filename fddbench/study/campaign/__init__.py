"""Monte Carlo campaigns: runs x contenders x scenarios on serial, process or Dask executors.

- :mod:`.contenders`: a detector with a tuning and overrides, and the one contender syntax;
- :mod:`.execute`: one work unit, a trial simulated once and scored against every contender;
- :mod:`.executors`: work units in this process, in a process pool, or on Dask;
- :mod:`.manifest`: the manifest and the output folder (resume rules);
- :mod:`.run`: :func:`run_campaign`, composed of named steps.
"""

from __future__ import annotations

from ...defaults import DEFAULT_RUNS, DEFAULT_SCENARIOS, DEFAULT_SEED
from .contenders import Contender, build_contenders, parse_scoped_sets, parse_tuning_args
from .execute import ScenarioRef, Task, execute_task, execute_tasks
from .run import CampaignResult, run_campaign

__all__ = [
    "DEFAULT_RUNS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SEED",
    "CampaignResult",
    "Contender",
    "ScenarioRef",
    "Task",
    "build_contenders",
    "execute_task",
    "execute_tasks",
    "parse_scoped_sets",
    "parse_tuning_args",
    "run_campaign",
]
