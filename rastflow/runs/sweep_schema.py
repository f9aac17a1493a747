"""The JSON Schema (draft 2020-12) of sweep files, for editors: :func:`sweep_schema`.

The key sets are the loader's (:mod:`rastflow.runs.sweep_file` and its parts
:mod:`~rastflow.runs.sweep_axes`, :mod:`~rastflow.runs.sweep_limits` and
:mod:`~rastflow.runs.sweep_spec`), imported from them, so the two cannot drift apart;
tests/runs/test_sweep_file.py checks the schema against the loader.
"""

from __future__ import annotations

from typing import Any

from rastflow.runs.sweep_axes import (
    DESIGNS,
    DISTRIBUTIONS,
    LOGNORMAL_KEYS,
    NORMAL_KEYS,
    RANGE_KEYS,
    SAMPLED_DESIGNS,
    TARGET_PATTERN,
)
from rastflow.runs.sweep_file import MCAP_MODES, SAVE_KEYS, SWEEP_KEYS
from rastflow.runs.sweep_limits import (
    GENERIC_METRICS,
    ID_PATTERN,
    METRIC_UNIT_KEY,
    REGISTERED_KEY,
    TABLE_KEYS,
    WINDOW_KEYS,
)
from rastflow.runs.sweep_spec import LIMIT_KEYS

_TOP_MEANINGS = {
    "version": "format version; must be 1",
    "diagram": "the diagram file to run, relative to this sweep file",
    "scenario": "a scenario file applied to every run, relative to this sweep file",
    "set": "fixed overrides for every run, as --set strings `NAME=value`",
    "seed": "the sweep seed: run i gets its own seed from it and i, and random and lhs "
            "designs draw their samples from a stream of it",
    "design": "how rows are made: grid (every combination), list (values zipped), random "
              "(independent draws) or lhs (Latin hypercube)",
    "samples": "number of runs drawn by a random or lhs design (not allowed for grid, list)",
    "parameters": "the swept --set paths (NAME, sub.NAME, block.param, sub.block.param, "
                  "simulation.key), in order, each with its values or distribution; a "
                  "random design may leave them out: a Monte Carlo over seeds alone",
    "metrics": "the columns computed from each run: column name -> a generic statistic of "
               "one signal or a registered metric",
    "limits": "pass/fail limits on metrics: column -> {min, max}, each a quantity or "
              "{table, x, column}",
    "save": "what is kept of each run: MCAP files and extra logged signals",
}
_AXIS_MEANINGS = {
    "values": "the values, as written (quantities like \"850 lbf\", numbers or names)",
    "start": "first value of an evenly spaced range; the values are written in its unit",
    "stop": "last value of the range (converted to the unit of `start`)",
    "num": "number of values in the range, `start` and `stop` included",
    "uniform": "uniform distribution [low, high]",
    "normal": "normal distribution {mean, std}",
    "lognormal": "log-normal distribution {median, sigma}; sigma is the standard "
                 "deviation of ln(x), dimensionless",
    "choice": "one of these options, each equally likely (random designs only)",
    "mean": "mean of the normal distribution",
    "std": "standard deviation, in a unit of the mean's dimension",
    "median": "median of the log-normal distribution (positive)",
    "sigma": "standard deviation of ln(x) (dimensionless, positive)",
}
_METRIC_MEANINGS = {
    "max": "the largest value of the signal (an alias or block.port) over the window",
    "min": "the smallest value of the signal over the window",
    "rms": "the root mean square of the signal over the window",
    "final": "the signal's last value in the window",
    "peak_to_peak": "max - min of the signal over the window",
    "mean": "the time average of the signal over the window",
    "metric": "the name of a registered metric; its other keys (but unit) are its options",
    "from": "start of the time window (default: the start of the run)",
    "to": "end of the time window (default: the end of the run)",
    "unit": "display unit of the column (values are stored SI)",
}
_LIMIT_MEANINGS = {
    "min": "the lowest passing value: a quantity in the metric's dimension, or a table",
    "max": "the highest passing value: a quantity in the metric's dimension, or a table",
}
_TABLE_MEANINGS = {
    "table": "a CSV file, relative to this sweep file: `#` comment lines, a header with units "
             "in brackets (`tension [lbf],limit [lbf]`), then at least two rows; its first "
             "column is x, strictly increasing",
    "x": "the swept parameter (numeric) the limit depends on; the table's first column is in "
         "its dimension",
    "column": "the table column holding the limit, in the dimension of the metric's unit; "
              "linear between rows, the end rows held beyond them",
}
_SAVE_MEANINGS = {
    "mcap": "which runs keep their MCAP recording: none, failed or all",
    "signals": "extra signals to log and save, besides those the metrics need",
}


def sweep_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a sweep file, with a description of every key.

    Its key sets are the loader's (:data:`~rastflow.runs.sweep_file.SWEEP_KEYS`,
    :data:`~rastflow.runs.sweep_axes.AXIS_KEYS`, ...). Like the
    diagram schemas it is at most as strict as the loader: quantities are checked to start
    with a number, not to carry a known unit.
    """
    from rastflow.model.schema import DIALECT, UNDESCRIBED

    def props(keys, meanings: dict[str, str], shapes: dict[str, Any]) -> dict[str, Any]:
        return {k: {"description": meanings.get(k, UNDESCRIBED), **shapes.get(k, {})}
                for k in keys}

    number = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
    quantity = {"type": "string", "pattern": rf"^\s*{number}",
                "description": "a number and a unit, like \"850 lbf\""}
    amount = {"anyOf": [{"type": "number"}, quantity]}
    value = {"anyOf": [{"type": "number"}, {"type": "boolean"}, {"type": "string"}],
             "description": "a number, a quantity like \"850 lbf\" or a name"}
    positive = {"anyOf": [{"type": "number", "exclusiveMinimum": 0}, quantity]}
    time = {"anyOf": [{"type": "number", "minimum": 0}, quantity]}

    def one(key: str, shape: dict[str, Any], description: str) -> dict[str, Any]:
        return {"type": "object", "description": description,
                "properties": props([key], _AXIS_MEANINGS, {key: shape}),
                "required": [key], "additionalProperties": False}

    axis_forms = {
        "values": one("values", {"type": "array", "items": value, "minItems": 1},
                      "a grid or list axis: its values"),
        "range": {"type": "object", "description": "a grid axis: evenly spaced values",
                  "properties": props(RANGE_KEYS, _AXIS_MEANINGS, {
                      "start": amount, "stop": amount,
                      "num": {"type": "integer", "minimum": 1}}),
                  "required": list(RANGE_KEYS), "additionalProperties": False},
        "uniform": one("uniform", {"type": "array", "items": amount, "minItems": 2,
                                   "maxItems": 2}, "a random or lhs axis: uniform"),
        "normal": one("normal", {"type": "object",
                                 "properties": props(NORMAL_KEYS, _AXIS_MEANINGS,
                                                     {"mean": amount, "std": positive}),
                                 "required": list(NORMAL_KEYS),
                                 "additionalProperties": False},
                      "a random or lhs axis: normal"),
        "lognormal": one("lognormal", {"type": "object",
                                       "properties": props(LOGNORMAL_KEYS, _AXIS_MEANINGS, {
                                           "median": positive,
                                           "sigma": positive}),
                                       "required": list(LOGNORMAL_KEYS),
                                       "additionalProperties": False},
                         "a random or lhs axis: log-normal"),
        "choice": one("choice", {"type": "array", "items": value, "minItems": 1},
                      "a random axis: equally likely options"),
    }
    per_design = {"grid": ("values", "range"), "list": ("values",),
                  "random": DISTRIBUTIONS, "lhs": ("uniform", "normal", "lognormal")}
    defs: dict[str, Any] = {f"axis.{k}": v for k, v in axis_forms.items()}
    for design, forms in per_design.items():
        defs[f"axes.{design}"] = {"description": f"an axis of a {design} design",
                                  "anyOf": [{"$ref": f"#/$defs/axis.{f}"} for f in forms]}
    defs["axis"] = {"description": "one swept parameter",
                    "anyOf": [{"$ref": f"#/$defs/axis.{f}"} for f in axis_forms]}
    window = {"from": time, "to": time, "unit": {"type": "string"}}
    generic = [{"type": "object", "description": f"`{kind}` of one signal",
                "properties": props((kind, *WINDOW_KEYS, METRIC_UNIT_KEY), _METRIC_MEANINGS,
                                    {kind: {"type": "string"}, **window}),
                "required": [kind], "additionalProperties": False}
               for kind in GENERIC_METRICS]
    registered = {"type": "object", "description": "a registered metric and its options",
                  "properties": props((REGISTERED_KEY, METRIC_UNIT_KEY), _METRIC_MEANINGS, {
                      REGISTERED_KEY: {"type": "string"}, "unit": {"type": "string"}}),
                  "required": [REGISTERED_KEY],
                  "additionalProperties": {"description": "an option of the metric"},
                  "not": {"anyOf": [{"required": [k]} for k in GENERIC_METRICS]}}
    defs["metric"] = {"description": "a metric column", "anyOf": generic + [registered]}
    defs["limit.table"] = {"type": "object",
                           "description": "a limit read from a table over a swept parameter",
                           "properties": props(TABLE_KEYS, _TABLE_MEANINGS,
                                               {k: {"type": "string", "pattern": r"\S"}
                                                for k in TABLE_KEYS}),
                           "required": list(TABLE_KEYS), "additionalProperties": False}
    bound = {"anyOf": [amount, {"$ref": "#/$defs/limit.table"}]}
    defs["limit"] = {"type": "object", "description": "pass/fail bounds of a metric",
                     "properties": props(LIMIT_KEYS, _LIMIT_MEANINGS,
                                         {"min": bound, "max": bound}),
                     "additionalProperties": False}
    top = {
        "version": {"const": 1},
        "diagram": {"type": "string"},
        "scenario": {"type": "string"},
        "set": {"type": "array", "items": {"type": "string", "pattern": "^[^=]+=.*$"}},
        "seed": {"type": "integer", "minimum": 0, "default": 0},
        "design": {"enum": list(DESIGNS)},
        "samples": {"type": "integer", "minimum": 1},
        "parameters": {"type": "object", "propertyNames": {"pattern": TARGET_PATTERN},
                       "additionalProperties": {"$ref": "#/$defs/axis"}},
        "metrics": {"type": "object", "propertyNames": {"pattern": ID_PATTERN},
                    "additionalProperties": {"$ref": "#/$defs/metric"}},
        "limits": {"type": "object", "additionalProperties": {"$ref": "#/$defs/limit"}},
        "save": {"type": "object",
                 "properties": props(SAVE_KEYS, _SAVE_MEANINGS, {
                     "mcap": {"enum": list(MCAP_MODES), "default": "none"},
                     "signals": {"type": "array", "items": {"type": "string"}}}),
                 "additionalProperties": False},
    }
    rules = []
    for design in DESIGNS:
        then: dict[str, Any] = {"properties": {"parameters": {
            "additionalProperties": {"$ref": f"#/$defs/axes.{design}"}}}}
        if design in SAMPLED_DESIGNS:
            # random without parameters: every run differs by its seed alone
            then["required"] = ["samples"] if design == "random" else ["samples", "parameters"]
        else:
            then["not"] = {"required": ["samples"]}
            then["required"] = ["parameters"]
        rules.append({"if": {"properties": {"design": {"const": design}},
                             "required": ["design"]}, "then": then})
    ordered = list(_TOP_MEANINGS) + sorted(SWEEP_KEYS - set(_TOP_MEANINGS))
    return {"$schema": DIALECT, "title": "rastflow sweep",
            "description": "A parameter sweep over a rastflow diagram, version 1: the "
                           "design, the swept parameters, the metrics and their limits.",
            "type": "object", "properties": props(ordered, _TOP_MEANINGS, top),
            "required": ["version", "diagram", "design"],
            "additionalProperties": False, "allOf": rules, "$defs": defs}
