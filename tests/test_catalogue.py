"""The block catalogue (``rastflow blocks``): read from the declarations, complete, light."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import textwrap

import pytest

from rastflow.errors import RegistryError
from rastflow.model.catalogue import (
    FROM_CLASS,
    FROM_DEFAULTS,
    describe_block,
    format_block,
    format_catalogue,
    unit_text,
)
from rastflow.registry import block_types

TYPES = list(block_types())


def test_format_block_mass():
    text = format_block("mass")
    for word in ("force", "N", "kg", "m/s", "position", "velocity", "Newton"):
        assert word in text, word
    assert "continuous" in text
    assert re.search(r"^\s+m\s+kg\s+float\s+1\s+> 0\s+mass$", text, re.MULTILINE), text


@pytest.mark.parametrize("type_name", TYPES)
def test_every_parameter_is_described_with_its_unit(type_name):
    cls = block_types()[type_name]
    desc = describe_block(type_name)
    fields = dataclasses.fields(cls.Params)
    assert [p["name"] for p in desc["params"]] == [f.name for f in fields]
    text = format_block(type_name)
    for fld, p in zip(fields, desc["params"], strict=True):
        assert p["unit"] == fld.metadata["unit"]
        assert p["kind"] == fld.metadata.get("kind", "float")
        assert p["doc"] == fld.metadata["doc"] and p["doc"] in text
        assert p["name"] in text
        if p["kind"] in ("float", "array"):
            assert p["unit_text"] in text, (type_name, p["name"])


@pytest.mark.parametrize("type_name", TYPES)
def test_description_is_plain_json_and_documented(type_name):
    desc = describe_block(type_name)
    json.dumps(desc, allow_nan=False)
    assert desc["summary"], f"`{type_name}` has no docstring"
    for key in ("inputs", "outputs", "states", "discrete_states"):
        for item in desc[key]:
            assert item["doc"], f"`{type_name}` {key} `{item['name']}` has no doc"
    assert set(desc["feedthrough"]) <= {p["name"] for p in desc["inputs"]}


def test_ports_follow_default_parameters():
    desc = describe_block("sum")
    assert desc["ports_from"] == FROM_DEFAULTS and desc["note"] == ""
    assert [p["name"] for p in desc["inputs"]] == ["in1", "in2"]   # signs "++"
    assert desc["feedthrough"] == ["in1", "in2"]
    assert desc["depends_on_params"]
    assert not describe_block("mass")["depends_on_params"]


def test_required_parameter_falls_back_to_class_attributes():
    desc = describe_block("table")
    assert desc["ports_from"] == FROM_CLASS
    assert "`file`" in desc["note"]
    file_param = next(p for p in desc["params"] if p["name"] == "file")
    assert file_param["required"] and file_param["default"] is None
    assert "required" in format_block("table") and "note:" in format_block("table")
    interp = next(p for p in desc["params"] if p["name"] == "interpolation")
    assert interp["choices"] == ["linear", "hold"] and interp["default"] == "linear"


def test_states_sample_time_and_noise():
    mass = describe_block("mass")
    assert [(s["name"], s["unit"]) for s in mass["states"]] == [("x", "m"), ("v", "m/s")]
    assert mass["sample_time"]["kind"] == "continuous"
    noise = describe_block("white_noise")
    assert noise["noise"] == ["w"]
    assert noise["sample_time"] == {"kind": "discrete", "period": 1e-3, "offset": 0.0}
    assert noise["discrete_states"] == []  # the sample is drawn at each hit, not stored
    assert "every 0.001 s" in format_block("white_noise")
    delay = describe_block("unit_delay")
    assert delay["feedthrough"] == [] and delay["discrete_states"][0]["name"] == "x"


def test_bounds_and_units():
    m = describe_block("mass")["params"][0]
    assert (m["exclusive_minimum"], m["minimum"], m["bounds"]) == (0.0, None, "> 0")
    c = describe_block("damper")["params"][0]
    assert (c["minimum"], c["bounds"], c["unit"]) == (0.0, ">= 0", "N*s/m")
    assert unit_text("@unit") == "unit of `unit`"
    assert unit_text("?").startswith("any")
    assert unit_text("N") == "N"


def test_catalogue_has_one_line_per_type():
    lines = format_catalogue().splitlines()
    rows = [line for line in lines if not line.startswith("*")]
    assert [r.split()[0] for r in rows] == TYPES
    mass = next(r for r in rows if r.startswith("mass "))
    assert "force -> x, v" in mass and "point mass" in mass
    assert any(r.startswith("table ") and "*" in r for r in rows)


def test_unknown_type_suggests_a_name():
    with pytest.raises(RegistryError, match="did you mean `mass`"):
        describe_block("mas")


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_rastflow_blocks_of_an_unknown_type_is_a_usage_error(extra):
    from click.testing import CliRunner

    from rastflow.cli import main

    res = CliRunner().invoke(main, ["blocks", "sprng", *extra])
    assert res.exit_code == 2
    assert res.output.strip() == ("error: rastflow blocks: unknown block type `sprng`; did you "
                                  "mean `spring`?")


def test_module_class_types_and_own_docstrings(tmp_path, monkeypatch):
    (tmp_path / "my_blocks.py").write_text(textwrap.dedent('''
        from dataclasses import dataclass
        from rastflow.block import Block, Params, Port, param

        class Plain(Block):
            type_name = "plain"
            outputs = (Port("y", "Pa", doc="pressure"),)

            @staticmethod
            def output():
                return 0.0

        class Fragile(Block):
            """Breaks when built."""
            type_name = "fragile"

            @dataclass(frozen=True)
            class Params(Params):
                gain: float = param("1", "gain", 1.0)

            def __init__(self, params=None):
                raise ValueError("needs hardware")
    '''), encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    plain = describe_block("my_blocks:Plain")
    assert plain["type"] == "my_blocks:Plain" and plain["summary"] == ""  # not Block's doc
    assert plain["outputs"][0]["unit"] == "Pa"
    fragile = describe_block("my_blocks:Fragile")
    assert fragile["ports_from"] == FROM_CLASS and "needs hardware" in fragile["note"]
    assert "gain" in format_block("my_blocks:Fragile")
    monkeypatch.delitem(sys.modules, "my_blocks", raising=False)


def test_catalogue_imports_no_plotting_or_integration():
    code = ("import sys; from rastflow.model import catalogue; "
            "from rastflow.registry import block_types; catalogue.format_catalogue(); "
            "[catalogue.format_block(t) for t in block_types()]; "
            "bad = [m for m in sys.modules if m.split('.')[0] == 'matplotlib' "
            "or m.startswith('scipy.integrate')]; print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_catalogue_is_plain_text():
    """No reST literal-block markers (`::`) and no internal wording in `rastflow blocks`."""
    from rastflow.model.catalogue import format_catalogue

    text = format_catalogue()
    assert "::" not in text and "``" not in text
    assert "default instance" not in text
    assert "air_wake" in text and "sampled at `period`:" in text
