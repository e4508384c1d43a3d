"""Figure margins in inches, set once, for the report's figures whose texts do not change size.

``fig.tight_layout()`` finds the margins by measuring every text of the figure (a draw of
all ticks and labels without rendering): a fifth of what a ``compare`` figure costs
(docs/speed.md). The comparison's figures have fixed fonts, titles of one or two lines and
axis ranges fixed by the task (the drive limit, the hit angle and velocity, the state box
of the policy maps, the FRF's band), so their margins are fixed too: :func:`fixed_margins`
sets those ``tight_layout`` found for them, with room to spare (a tick label one character
wider still fits).
"""

from __future__ import annotations

from typing import Any


def fixed_margins(
    fig: Any,
    *,
    left: float = 0.9,
    right: float = 0.25,
    top: float = 0.42,
    bottom: float = 0.62,
    gap: float = 0.2,
) -> None:
    """Place the subplots of ``fig`` with these margins and ``gap`` between rows [inches]."""
    width, height = fig.get_size_inches()
    grid = fig.axes[0].get_subplotspec().get_topmost_subplotspec().get_gridspec()
    rows = grid.nrows
    top_f, bottom_f = 1.0 - top / height, bottom / height
    mean_axes_in = ((top_f - bottom_f) * height - (rows - 1) * gap) / rows  # (matplotlib's unit of hspace)
    fig.subplots_adjust(
        left=left / width,
        right=1.0 - right / width,
        top=top_f,
        bottom=bottom_f,
        hspace=gap / mean_axes_in if rows > 1 else None,
    )
