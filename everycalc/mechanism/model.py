"""A mechanism: a connected system, the roles of its parts, and how to show it."""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..dae import Dae
from ..errors import EveryCalcError
from ..system import System
from ..toml_file import read_toml
from . import back_drive, brownout, graph_file, parts, slip, supply_limit, templates
from .roles import Body, Roles, Target, find_roles


@dataclass
class Mechanism:
    """A connected system plus what the engine and the studies need to know about it:
    its roles (``roles``: supplies, controllers, motor groups, targets), read off the
    graph.  The one-target, one-controller names below are the roles' (``target``,
    ``position``, ``speed``, ...), for the studies that need one of each."""
    name: str
    system: System
    roles: Roles
    speed_loss_constant: float = 0.81
    display_units: dict = field(default_factory=dict)
    keys_given: tuple = ()      # the file's "section.key"s, for showing a parameter by the file's name
    # dae -> (file key -> (parameter, scale), name it lacks -> why): the file format's names
    name_tables: Callable | None = field(default=None, repr=False)
    _dae: Dae | None = None
    brownout: object = None     # mechanism/brownout.py's BrownoutSettings: a [brownout] section, else None
    # The modes switched at events (hybrid.py's Automaton): a brownout, a supply limit's
    # timer, a wheel's slip latch; () for a mechanism without modes.
    automata: tuple = ()
    # parameter -> (Bounds, why): the values that keep a mechanism with the seed's gearbox never
    # back-driven (mechanism/back_drive.py); a study's value outside is refused with the why.
    guards: dict = field(default_factory=dict)
    # (data, si, components) it was built from, for worker processes to build it again
    # (studies/sweep_workers.py): None where its components cannot be pickled
    source: tuple | None = field(default=None, repr=False, compare=False)
    # the same with the components as given, for this process to build a twin of it from
    # (mechanism/back_drive.py's lossy twin); None for a mechanism built in code
    built_from: tuple | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if not self.automata:   # a brownout's, each controller's lower supply limit, each slip latch's,
            # each lossy gearbox's direction of power
            self.automata = (brownout.automata(self.brownout, self.roles)
                             + supply_limit.automata(self.system, self.roles) + slip.automata(self.system)
                             + back_drive.automata(self.system))
        # the values a study may give a dwell that is a parameter (supply_limit.guards)
        self.guards = supply_limit.guards(self.system, self.roles) | self.guards

    @classmethod
    def of_system(cls, system: System, targets: list[Target], **fields) -> "Mechanism":
        """A mechanism of a connected system with its targets; the roles found from the graph."""
        return cls(name=fields.pop("name", system.name), system=system, roles=find_roles(system, targets),
                   **fields)

    @property
    def dae(self) -> Dae:
        if self._dae is None:
            dae = self.system.flatten(keep={body.component for body in self.roles.targets})
            if self.name_tables is not None:
                dae.aliases, dae.missing = self.name_tables(dae)
            dae.guards = {k: v for k, v in self.guards.items() if k in dae.p_names}
            self._dae = dae
        return self._dae

    @classmethod
    def from_file(cls, path: str | Path, components=None) -> "Mechanism":
        return cls.from_dict(read_toml(path), components=components)

    @classmethod
    def from_dict(cls, data: dict, *, si: bool = False, components=None, varying: bool = False) -> "Mechanism":
        """A mechanism from a file's data (sections of keys), with a file's rules: a
        quantity with a dimension needs its unit (``"2 in"``).  ``si=True`` is the path
        for code that builds the data in SI numbers: there a bare number is SI.
        A graph file (``[components.NAME]`` and ``connections``: graph_file.py) may name
        the user's own types, ``components``: a parts file's path, a list of Component
        classes, or a dict of type name -> class (parts.py).  ``varying``: its duties may change
        in time (an FMU's inputs), so every gearbox that loses power knows which way power flows
        (fmu/interface.with_varying_inputs)."""
        if graph_file.is_graph(data):
            system, targets, fields = graph_file.build(data, si, components, varying)
        elif components is not None:
            raise EveryCalcError("components name types for a graph file ([components.NAME] tables); this is a "
                                 "template file (kind = ...): leave them out.")
        else:
            system, targets, fields = templates.build(data, si, varying)
        mech = cls.of_system(system, targets, **fields)
        travels = parts.portable(components)
        # once checked: a mechanism's data is shallow.  Classes that cannot be pickled: no
        # worker can build it again, and a sweep runs in this process.
        data = copy.deepcopy(data)
        mech.built_from = (data, si, components)
        mech.source = None if travels is False else (data, si, travels)
        return mech

    # -- the roles of a one-target mechanism --------------------------------------
    @property
    def body(self) -> Body:
        return self.roles.one("targets")

    @property
    def target(self) -> Target:
        return self.body.target

    @property
    def kind(self) -> str:
        return self.body.kind

    @property
    def position(self) -> str:
        return self.body.position

    @property
    def speed(self) -> str:
        return self.body.speed

    @property
    def effort(self) -> str:
        return self.body.effort

    @property
    def free_speed_expr(self):
        return self.body.free_speed

    @property
    def traction(self) -> bool:
        return self.body.clamp is not None

    @property
    def supply(self):
        return self.roles.one("supplies")

    @property
    def controller(self):
        return self.roles.one("controllers")

    @property
    def motor(self):
        return self.roles.one("motors")

    @property
    def motor_current(self) -> str:
        return self.motor.current

    @property
    def supply_current(self) -> str:
        return self.controller.supply_current

    @property
    def bus_voltage(self) -> str:
        return self.controller.bus

    # -- names --------------------------------------------------------------------
    def resolve(self, name: str) -> tuple[str, float]:
        """(parameter, scale) for a parameter's name or a file key; see ``Dae.resolve``."""
        return self.dae.resolve(name)

    def file_names(self) -> dict[str, tuple[str, float]]:
        """Parameter -> (the key the file set it by, scale: parameter = scale * key's value),
        for the parameters the file named otherwise (drive.diameter for drive.radius)."""
        aliases = self.dae.aliases
        return {aliases[k][0]: (k, aliases[k][1]) for k in self.keys_given if k in aliases}
