"""In-memory description of a co-simulation system (the content of an SSP
``SystemStructure.ssd``).

A :class:`System` has components (an FMU file, an instance name, parameter
values), connections (output -> input) and a default experiment.  The SSP
module reads and writes it; the master runs it.  Nothing here knows the
shimmy system (:mod:`orchestrator.shimmy.system`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Component", "Connection", "Experiment", "System"]


@dataclass
class Component:
    """One FMU instance.

    Attributes
    ----------
    name : str
        Instance name (unique in the system).
    source : str
        Path of the FMU file (absolute, or relative to the SSP/SSD).
    parameters : dict
        Parameter name -> value (float, int, bool or str) bound at
        initialization.
    step_ratio : int
        Multirate: this FMU steps once every ``step_ratio`` base steps.
    """

    name: str
    source: str
    parameters: dict = field(default_factory=dict)
    step_ratio: int = 1


@dataclass(frozen=True)
class Connection:
    """``start.start_var`` (an output) drives ``end.end_var`` (an input)."""

    start: str
    start_var: str
    end: str
    end_var: str

    def __str__(self):
        return f"{self.start}.{self.start_var} -> {self.end}.{self.end_var}"


@dataclass
class Experiment:
    """Default experiment [s]."""

    start: float = 0.0
    stop: float = 10.0
    step: float = 1e-3


@dataclass
class System:
    """Components, connections and default experiment of a co-simulation."""

    name: str
    components: list
    connections: list
    experiment: Experiment = field(default_factory=Experiment)

    def component(self, name):
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)
