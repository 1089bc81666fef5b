"""What a figure function drew, taken where it saves: the Figure objects, their layout done.

The figures are made with matplotlib's Figure, never pyplot (``armcosim.display.plotting``), so there is no
global registry to look in; ``Figure.savefig`` is wrapped for the call instead."""

from __future__ import annotations


def saved_figures(draw, *args) -> list:
    """Every Figure ``draw(*args)`` saved, in order, each after its savefig (renderer and layout
    final)."""
    import matplotlib.figure

    kept = []
    original = matplotlib.figure.Figure.savefig

    def keep(fig, *a, **k):
        result = original(fig, *a, **k)
        kept.append(fig)
        return result

    matplotlib.figure.Figure.savefig = keep
    try:
        draw(*args)
    finally:
        matplotlib.figure.Figure.savefig = original
    return kept


def legend_outside(fig, ax) -> bool:
    """The axes' legend lies wholly to the right of them (or there is none)."""
    renderer = fig._get_renderer()
    legend = ax.get_legend()
    return legend is None or legend.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
