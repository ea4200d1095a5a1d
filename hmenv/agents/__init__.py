"""Search agents for hmenv tasks on one ask/tell interface (:mod:`hmenv.agents.base`).

``agents.make("pso")`` builds an agent with the paper's hyperparameters (Appendix B) unless
overridden; ``agent.run(task, budget=5000, seed=0)`` returns a :class:`RunResult`. Every agent
takes a warm start, ``agents.make(name, x0=x)``: the design vector x is evaluated first and
seeds the search (:class:`Agent`; each agent's docstring says how).

- ``ga``, ``pso``, ``sa``: the paper's three (:class:`GA`, :class:`PSO`, :class:`SA`).
- ``cmaes``: CMA-ES from ``cma`` (:class:`CMAES`); ``de``: scipy's differential evolution
  (:class:`DE`); ``random``: uniform random search (:class:`RandomSearch`).
- ``lbfgs``, ``memetic``: multi-start L-BFGS-B on the exact adjoint gradient, and CMA-ES
  polished by it (:mod:`hmenv.agents.gradient`; a value-and-gradient costs 2 of the budget).
- ``inverse``: designs proposed by the equilibrium gap (inverse statics at the target shape,
  no solve) judged and refined on true solves (:mod:`hmenv.agents.inverse`).
- ``sac``, ``ppo``: stable-baselines3 policies trained on ``HardMagBeam-v0``
  (:mod:`hmenv.agents.rl`, the optional ``rl`` extra; without it, making one raises ImportError
  with install steps).
"""

from __future__ import annotations

from typing import Any

from .base import Agent, AgentTask, GradientTask, History, RunResult, RunTrace, Search
from .cmaes import CMAES
from .de import DE
from .ga import GA
from .gradient import LBFGS, Memetic
from .inverse import InverseStatics
from .pso import PSO
from .random_search import RandomSearch
from .rl import PPO, SAC
from .sa import SA

_AGENTS = {
    cls.name: cls
    for cls in (GA, PSO, SA, CMAES, DE, RandomSearch, LBFGS, Memetic, InverseStatics, SAC, PPO)
}


def names() -> tuple[str, ...]:
    """Registered agent names."""
    return tuple(_AGENTS)


def make(
    name: str,
    /,
    *,
    budget: int | None = None,
    dimension: int | None = None,
    force: bool = False,
    **hyperparameters: Any,
) -> Agent:
    """The agent ``name`` with its hyperparameters (see each class's docstring).

    Every hyperparameter is checked here against its declared type and finite range
    (:func:`hmenv.agents.base.setting`); with the run's ``budget`` and task ``dimension``,
    also what depends on them (:meth:`Agent.check_run`), so that a run never starts with a
    setting it cannot use. A bad one raises ValueError naming it (an unknown one TypeError).
    ``force`` lets a run's sizes take more than ``COSTS["search_bytes"]`` of memory.
    """
    if name not in _AGENTS:
        raise ValueError(f"name: unknown agent {name!r}; registered: {', '.join(_AGENTS)}")
    agent = _AGENTS[name](**hyperparameters)
    if budget is not None or dimension is not None:
        if budget is None or dimension is None:
            raise ValueError("budget, dimension: give both or neither")
        agent.check_run(dimension, budget, force)
    return agent


__all__ = [
    "CMAES",
    "DE",
    "GA",
    "InverseStatics",
    "LBFGS",
    "PPO",
    "PSO",
    "SA",
    "SAC",
    "Agent",
    "AgentTask",
    "GradientTask",
    "History",
    "Memetic",
    "RandomSearch",
    "RunResult",
    "RunTrace",
    "Search",
    "make",
    "names",
]
