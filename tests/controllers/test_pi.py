"""The PI controller's parameters: gains in the units of the wired ports."""

from __future__ import annotations

import pytest


def test_gains_take_the_units_of_the_wired_ports(tmp_path):
    """`Kp: 400 N/m` on a controller from metres to newtons (it was refused: gains were
    unit 1); a bare number stays SI; a gain of the wrong dimension is a located error."""
    import rastflow
    from rastflow.errors import RastflowError

    def diagram(kp: str) -> str:
        path = tmp_path / "pi.yaml"
        path.write_text(f"""version: 1
blocks:
  - {{id: src, type: constant, params: {{value: 1 m, unit: m}}}}
  - {{id: c, type: pi, params: {{Kp: {kp}, Ki: 10 N/m/s, unit: m, out_unit: N}}}}
connections:
  - {{from: src.y, to: c.ref}}
  - {{from: src.y, to: c.meas}}
simulation: {{t_end: 0.01 s, dt: 1 ms}}
""")
        return str(path)

    params = rastflow.load(diagram("400 N/mm")).resolved_params["c"]
    assert params["Kp"] == 400_000.0 and params["Ki"] == 10.0
    assert rastflow.load(diagram("400")).resolved_params["c"]["Kp"] == 400.0
    with pytest.raises(RastflowError, match=r"pi.yaml:4:.*`Kp`.*expected"):
        rastflow.load(diagram("400 N/s"))
