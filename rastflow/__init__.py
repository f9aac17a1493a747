"""rastflow: a block-diagram simulator for hydraulic winch control.

Public API (imported lazily, so ``rastflow --help`` stays fast)::

    import rastflow
    model = rastflow.load("diagrams/examples/mass_spring_damper.yaml", overrides=["k=120"])
    result = rastflow.simulate(model, out="run.mcap")
    x = result["mass.x"]          # numpy array, SI units, sampled at result.t
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "load": "rastflow.api",
    "simulate": "rastflow.api",
    "simulate_batch": "rastflow.engine.batch",
    "with_params": "rastflow.engine.batch",
    "sweep": "rastflow.runs.sweep",
    "steady_state": "rastflow.analysis.steady",
    "linearize": "rastflow.analysis.linear",
    "load_diagram": "rastflow.diagram",
    "compile_model": "rastflow.model.compile",
    "CompiledModel": "rastflow.model.compiled",
    "Result": "rastflow.recording.result",
    "read_mcap": "rastflow.recording",
    "Block": "rastflow.block",
    "Port": "rastflow.block",
    "State": "rastflow.block",
    "SampleTime": "rastflow.block",
    "SameUnit": "rastflow.block",
    "UnitProduct": "rastflow.block",
    "UnitFunction": "rastflow.block",
    "Params": "rastflow.block",
    "param": "rastflow.block",
    "compiled_as": "rastflow.block",
    "register": "rastflow.registry",
    "RastflowError": "rastflow.errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'rastflow' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
