"""``python -m rastflow.cli.compile_loop METHOD``: the second process of
:mod:`rastflow.codegen.aside`, which compiles METHOD's variable-step loop into numba's cache
by running a one-block diagram with it, then prints what numba compiled as JSON
(:func:`rastflow.codegen.jit.compile_seconds`). It exits at once when its stdin reaches
end of file: the run that started it closed it, or ended.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading

#: the smallest diagram that reaches the compiled variable-step loop
DIAGRAM = """\
version: 1
name: compile_loop
blocks:
  - {id: lag, type: first_order_lag, params: {tau: 0.1 s}}
  - {id: one, type: constant, params: {value: 1, unit: "1"}}
connections:
  - {from: one.y, to: lag.u}
simulation: {t_end: 0.01 s}
"""


def _end_with_the_parent() -> None:
    # the raw descriptor, not sys.stdin: a daemon thread inside the buffered reader would
    # hold its lock when the interpreter shuts down (a fatal error at exit)
    while os.read(0, 4096):          # b"" at end of file only
        pass
    os._exit(1)


def main(argv: list[str]) -> int:
    threading.Thread(target=_end_with_the_parent, daemon=True).start()
    from rastflow.api import load, simulate
    from rastflow.codegen.jit import compile_seconds

    solver = {"ros34pw2": "rosenbrock"}.get(argv[0], argv[0])
    with tempfile.TemporaryDirectory(prefix="rastflow-compile-loop-") as folder:
        path = os.path.join(folder, "compile_loop.yaml")
        with open(path, "w", encoding="utf-8") as out:
            out.write(DIAGRAM)
        simulate(load(path), solver=solver, backend="numba")
    print(json.dumps(compile_seconds()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
