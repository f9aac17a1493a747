"""lay_out_tight: the same pixels as ``fig.tight_layout()``, one pass fewer when saved."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from rastflow.files import lay_out_tight  # noqa: E402


def _figure() -> Figure:
    fig = Figure(figsize=(6.4, 4.4), dpi=110)
    ax = fig.subplots()
    mesh = ax.pcolormesh(np.arange(4), np.arange(3), np.arange(12.0).reshape(3, 4),
                         shading="nearest")
    fig.colorbar(mesh, ax=ax, label="deviation / limit")
    ax.text(1.0, 1.0, "0.93", ha="center", va="center", fontsize=6.5)
    ax.set_xlabel("tension_set [lbf]")
    ax.set_ylabel("v_peak [ft/s]")
    return fig


def _saved(fig: Figure) -> tuple[bytes, int]:
    passes = []
    draw = fig.draw

    def counted(renderer):
        passes.append(renderer)
        return draw(renderer)

    fig.draw = counted
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue(), len(passes)


def test_lay_out_tight_saves_the_same_pixels_in_one_pass():
    plain = _figure()
    plain.tight_layout()
    ours = _figure()
    lay_out_tight(ours)
    assert ours.get_layout_engine() is None
    (want, plain_passes), (got, our_passes) = _saved(plain), _saved(ours)
    assert got == want
    assert (plain_passes, our_passes) == (2, 1)
