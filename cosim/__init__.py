"""Co-simulation of the Han & Wang controller against the plant: scenarios, sweeps,
studies, results, the ``cosim`` command.

The public API (``cosim.api``, loaded on first use so that ``cosim --help`` stays fast)::

    import cosim

    scenario = cosim.load_scenario("example1", Ts=0.01, delay_samples=1)
    result = cosim.run(scenario)                  # controller FMU against plant FMU
    results = cosim.sweep("example1", out="out/s", settings={"Ts": [1e-3, 1e-2]})
    results.largest_safe_Ts(controller="qp", delay_samples=0)
"""

from __future__ import annotations

from typing import Any

#: The names of the public API (``cosim.api``).
__all__ = ["Results", "load_scenario", "read_results", "reference", "run", "study", "sweep"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from cosim import api

        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")
