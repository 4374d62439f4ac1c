"""What the fork server of local processes (executors.pool_context) imports before it forks
any worker: the tasks' modules and the compiled maths from numba's cache, once for all the
workers it forks, rather than in each of them. From a cold cache nothing is loaded here (at
once) and each worker compiles what it needs, as it would anyway."""

from ..warm_up import load_cached
from . import check_report, montecarlo, sweep  # noqa: F401

load_cached()
