"""Imported by the pools' forkserver process only, for commands whose workers draw figures
(``rastflow report``, ``rastflow compare``): matplotlib's Agg canvas and the font a figure's
text needs, loaded once in the server instead of once per worker (0.3-0.5 s each on the
2-core development VM). Nothing is drawn that a worker sees; no thread is started."""

import io

import matplotlib.backends.backend_agg  # noqa: F401 - the canvas a Figure saves through
from matplotlib.figure import Figure


def _warm_fonts() -> None:
    fig = Figure(figsize=(1.0, 1.0))
    fig.text(0.5, 0.5, "0")
    fig.savefig(io.BytesIO(), format="png", dpi=10)


_warm_fonts()
