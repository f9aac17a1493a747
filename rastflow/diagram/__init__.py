"""YAML diagrams -> plain frozen :class:`DiagramSpec` data (knows nothing of blocks)."""

from rastflow.diagram.parse import diagram_hash, load_diagram, parse_override
from rastflow.diagram.spec import BlockSpec, Connection, DiagramSpec, ParameterSpec, Value

__all__ = ["BlockSpec", "Connection", "DiagramSpec", "ParameterSpec", "Value", "diagram_hash",
           "load_diagram", "parse_override"]
