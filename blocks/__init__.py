"""rastflow's block library (installed as ``rastflow.blocks``).

Importing this package registers every block type; the engine finds it through the
``rastflow.blocks`` entry-point group, like any third-party block package.
"""

from rastflow.blocks import contact, discrete, linear, mechanical, sources  # noqa: F401 - registers
