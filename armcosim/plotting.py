"""The few lines every figure of the project shares: a headless backend and a uniform finish."""

from __future__ import annotations

from pathlib import Path

from .files import replacing


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed, in CI or on a server)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path, axes=(), dpi: int = 110) -> Path:
    """Grid the given axes, lay out, write the PNG and free the figure."""
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    try:
        with replacing(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        pyplot().close(fig)
    return Path(path)
