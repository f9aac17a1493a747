"""What every figure rastflow saves shares (matplotlib is imported by the caller)."""

from __future__ import annotations


def lay_out_tight(fig) -> None:
    """``fig.tight_layout()``, then no layout engine left on the figure.

    ``tight_layout`` leaves a placeholder engine behind, and ``savefig`` then makes one more
    pass over every artist (text laid out, nothing drawn) for that engine, which does
    nothing: a sixth of a sweep's heatmap time on the 2-core development VM. The pixels are
    the same (``tests/test_figures.py``)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
