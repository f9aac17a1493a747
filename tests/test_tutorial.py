"""Every command of docs/tutorial.md runs and exits as the tutorial says (0; 4 for the
compare step, which shows a failing drive).

The commands are the lines of the fenced ```sh blocks, in document order; each must start
with ``rastflow `` (so nothing in a runnable block escapes the test) and runs in-process
through click's CliRunner on ``rastflow.cli.main``, in a temporary folder holding a copy of
``diagrams/`` (so ``diagrams/...`` paths resolve, the outputs land there and the tutorial's
params-file edit is made on the copy, never on the repository). A line carrying
``# not run in tests`` is skipped (only its subcommand's ``--help`` is checked).
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from rastflow.cli import main

ROOT = Path(__file__).resolve().parent.parent
TUTORIAL = ROOT / "docs" / "tutorial.md"
SKIP_MARK = "# not run in tests"

# step 4's edit of diagrams/params/ra_cable.yaml, applied before the command writing
# run_edit.mcap (the tutorial shows the original line in a ```yaml block)
PARAMS = Path("diagrams") / "params" / "ra_cable.yaml"
EDIT_BEFORE = "  K_p: {value: 0.2,"
EDIT_AFTER = "  K_p: {value: 0.8,"
EDIT_OUTPUT = "run_edit.mcap"


def tutorial_commands() -> list[tuple[str, bool]]:
    """``(line, runnable)`` for every command line of the ```sh blocks, in order."""
    text = TUTORIAL.read_text(encoding="utf-8")
    out = []
    for block in re.findall(r"^```sh\n(.*?)^```", text, flags=re.M | re.S):
        for line in block.splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                out.append((line, SKIP_MARK not in line))
    return out


def invoke(args: list[str]):
    return CliRunner().invoke(main, args, catch_exceptions=False)


def test_tutorial_blocks_are_rastflow_commands():
    commands = tutorial_commands()
    assert sum(runnable for _, runnable in commands) >= 6, commands
    for line, _ in commands:
        assert line.startswith("rastflow "), f"not a rastflow command in a sh block: {line}"
    text = TUTORIAL.read_text(encoding="utf-8")
    assert EDIT_BEFORE in text, "the tutorial no longer shows the K_p line it edits"
    assert EDIT_BEFORE in (ROOT / PARAMS).read_text(encoding="utf-8")
    assert "(coming)" not in text


def test_tutorial_commands_run(tmp_path, monkeypatch):
    shutil.copytree(ROOT / "diagrams", tmp_path / "diagrams")
    monkeypatch.chdir(tmp_path)
    ran = []
    for line, runnable in tutorial_commands():
        args = shlex.split(line, comments=True)[1:]
        if not runnable:
            res = invoke([args[0], "--help"])
            assert res.exit_code == 0, f"{line}\n{res.output}"
            continue
        if EDIT_OUTPUT in args:
            params = tmp_path / PARAMS
            text = params.read_text(encoding="utf-8")
            assert EDIT_BEFORE in text
            params.write_text(text.replace(EDIT_BEFORE, EDIT_AFTER), encoding="utf-8")
        res = invoke(args)
        # compare exits 4 when a diagram fails its limit, as the tutorial says it does
        expected = 4 if args[0] == "compare" else 0
        assert res.exit_code == expected, f"`{line}` exited {res.exit_code}:\n{res.output}"
        ran.append(line)
    assert ran

    # what the text says about the outputs
    for name in ("run.mcap", "run_kp.mcap", EDIT_OUTPUT, "compare.png", "diagram.dot",
                 "compare/compare.md", "compare/bounce.png"):
        assert (tmp_path / name).is_file(), name
    rows = json.loads((tmp_path / "compare" / "compare.json").read_text())
    peaks = {r["diagram_name"]: r["peak_lbf"] for r in rows}
    assert peaks["legacy_no_accumulator"] > 5500 > peaks["legacy_pump_control"]
    assert peaks["secondary_control"] < 5500

    def described(run: str) -> dict:
        res = invoke(["inspect", run, "--json"])
        assert res.exit_code == 0, res.output
        return json.loads(res.output)

    base, kp, edit = (described(r) for r in ("run.mcap", "run_kp.mcap", EDIT_OUTPUT))
    assert base["parameters"]["secondary/tension_pi"]["K_p"] == pytest.approx(0.2)
    assert kp["run"]["overrides"] == ["K_p=0.8"]
    assert kp["parameters"]["secondary/tension_pi"]["K_p"] == pytest.approx(0.8)
    assert edit["run"]["overrides"] == []
    assert edit["parameters"]["secondary/tension_pi"]["K_p"] == pytest.approx(0.8)
