"""Plain frozen data describing a flattened diagram, with source locations kept.

This is the output of :func:`rastflow.diagram.load_diagram` and the input of
:func:`rastflow.model.compile.compile_model`. Subsystems are already flattened (block paths like
``primary/pump``), ``$parameter`` references already substituted, overrides applied. Values
are still *as written* (``"850 lbf"``): units are converted at compile time, against the
unit each block field declares.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rastflow.errors import Location


@dataclass(frozen=True)
class Value:
    """A raw value, where it was written, and where it was used (for ``$name`` references)."""

    raw: Any
    loc: Location
    used_at: Location | None = None
    note: str = ""
    via: str = ""
    # the diagram parameters this value comes from, through ``$name`` references and
    # subsystem ``parameters:``: top-level names, and a subsystem's as ``sub.name`` (what
    # ``with_params`` of such a name changes)
    origins: tuple[str, ...] = ()

    @property
    def where(self) -> Location:
        """The location to blame for a bad value: where it was written (for a ``$name``
        reference, the parameter's definition; the message names the reference)."""
        return self.loc


@dataclass(frozen=True)
class BlockSpec:
    path: str
    type: str
    params: dict[str, Value]
    initial: dict[str, Value]
    loc: Location
    type_loc: Location


@dataclass(frozen=True)
class Connection:
    src: str          # "block/path.port"
    dst: str
    loc: Location     # where the target was written
    src_loc: Location | None = None


@dataclass(frozen=True)
class ExposedPort:
    """A port a subsystem file exposes (``ports:``), checked even when nothing wires it."""

    target: str       # "sub/block.port"
    kind: str         # "input" or "output"
    loc: Location


@dataclass(frozen=True)
class ParameterSpec:
    """A named diagram parameter (top level), for reports and ``rastflow check``."""

    name: str
    value: Value
    doc: str = ""


@dataclass(frozen=True)
class DiagramSpec:
    """A whole diagram, flattened.

    ``files`` holds the bytes of every file read (diagram, subsystems, params files,
    scenario), keyed by path relative to the main diagram's folder when possible;
    ``overrides`` the ``--set`` strings as given.
    """

    path: str
    name: str
    blocks: tuple[BlockSpec, ...]
    connections: tuple[Connection, ...]
    simulation: dict[str, Any]
    simulation_locs: dict[str, Location]
    parameters: tuple[ParameterSpec, ...] = ()
    aliases: dict[str, str] = field(default_factory=dict)
    exposed: tuple[ExposedPort, ...] = ()
    files: dict[str, bytes] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    scenario: str | None = None
    metric: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    #: a replay of an untrusted run file: every file read (parameters of kind ``path``
    #: too) must be inside this folder, and no block type may import a module
    confine_to: str | None = None
    #: notes on the overrides (a bare number over a value written in lbf), one line each,
    #: which the command line prints
    notes: tuple[str, ...] = ()
    #: each setting of ``simulation`` that is written (the file, a scenario, ``--set``) as
    #: it is written (``"2 kHz"``); the others are defaults
    simulation_written: dict[str, Any] = field(default_factory=dict)
    #: the diagram parameters of the subsystems, named as ``--set`` takes them
    #: (``sub.name``, ``sub.inner.name``), with the values they got (a default, the
    #: including diagram's ``parameters:``, a ``--set``)
    subsystem_parameters: tuple[ParameterSpec, ...] = ()
