"""The few lines every figure of the project shares: figures without pyplot and a uniform finish.

Figures are made as ``matplotlib.figure.Figure`` objects, never through pyplot: no display and no
global figure registry are involved (headless in CI or on a server), nothing needs closing, and
``armcosim run`` does not pay pyplot's import (a quarter of a second here).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from ..filesystem.writes import replacing


def subplots(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8, 5), **kwargs):
    """(figure, axes) as ``pyplot.subplots`` returns them, on a figure of its own."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def plain_log_ticks(ax) -> None:
    """Label a log axis that spans a decade or two at 1-2-5 values in plain numbers, its minor
    ticks unlabelled: matplotlib's default labels every minor tick of a short span as 3×10⁻¹,
    4×10⁻¹, … and they run into each other."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def legend_beside(ax, handles=None, x: float = 1.01) -> None:
    """A legend to the right of the axes (at ``x`` in axes widths), never over the data; none when
    the axes have nothing labelled. ``handles``: the lines to list (a twin axis's too)."""
    handles = ax.get_legend_handles_labels()[0] if handles is None else handles
    if handles:
        ax.legend(handles, [h.get_label() for h in handles], loc="upper left", bbox_to_anchor=(x, 1.0), fontsize=7,
                  borderaxespad=0.0)


def save(fig, path: Path, axes=(), dpi: int = 110) -> Path:
    """Grid the given axes, lay out and write the PNG (whole, or not at all)."""
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    return Path(path)


def _matplotlib_ready() -> None:
    """matplotlib imported and a first, tiny figure drawn: a first drawing loads the fonts and
    fills the text layout caches, which made a campaign's first figure take 0.9 s instead of 0.5 s
    (measured: a tiny figure first costs 0.06 s). Done while the caller's runs go on."""
    import io

    fig, ax = subplots(1, 1, figsize=(1.5, 1.0))
    ax.plot([0, 1], [0, 1], "o", label="a")
    ax.set_ylabel("y (rad)", fontsize=8)
    legend_beside(ax)
    fig.suptitle("t")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(io.BytesIO(), dpi=20, format="png")


def _helper_start(parent: int) -> None:
    """In the helper: Ctrl-C is the caller's to handle (a helper's traceback would only be noise),
    the helper ends when its caller is gone (killed, say: a forked helper would otherwise wait for
    work forever, holding the caller's stdout open), and matplotlib is imported at once."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()
    _matplotlib_ready()


def _nothing() -> None:
    """A first task, so that the helper process starts (and imports matplotlib) right away."""


class DrawnFigure:
    """A figure ``FigureHelper.start`` began: ``result()`` is what the drawing function returned
    (its exceptions raised here, as if it had run here)."""

    def __init__(self, helper: FigureHelper, fn, args: tuple, future) -> None:
        self._helper, self._fn, self._args, self._future = helper, fn, args, future

    def result(self):
        if self._future is not None:
            try:
                return self._future.result()
            except BrokenProcessPool:
                pass
        return self._helper._drawn_here(self._fn, self._args)


class FigureHelper:
    """Draws figures in a helper process started at once, so that matplotlib's import (0.4 s
    here) runs on the second core while the caller co-simulates; where processes cannot be
    forked, or on one core, or in a process that runs other threads already, or if the helper
    dies, the figure is drawn in this process instead.

    ``draw(fn, *args)`` returns what ``fn(*args)`` returns (``fn`` must be a module-level
    function); its exceptions are raised here, as if it had run here."""

    def __init__(self, enabled: bool = True) -> None:
        self._pool: ProcessPoolExecutor | None = None
        if not enabled:  # the caller knows there is no core to spare for it
            return
        # forked only from a process with no other thread: a fork copies no thread, and a lock one
        # of them held (an import's, say) would stay held in the helper for ever
        if ("fork" in multiprocessing.get_all_start_methods() and (os.cpu_count() or 1) > 1
                and threading.active_count() == 1):
            try:
                self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"),
                                                 initializer=_helper_start, initargs=(os.getpid(),))
                self._pool.submit(_nothing)
            except OSError:  # no processes left to fork: draw here
                self._pool = None

    def prepare(self) -> None:
        """A core has come free (the caller's last runs are in flight): where there is no helper,
        import matplotlib now, here, so that the import overlaps those runs instead of following
        them. In the caller's thread, never a thread of its own: an import running beside another
        thread's (Dask's, or the caller's pandas for the tables) can deadlock on a module both
        need, and Python then hands one of them a half-made module (in CI: "Unable to import
        Axes3D", from matplotlib)."""
        if self._pool is None:
            _matplotlib_ready()

    def draw(self, fn, *args):
        """Draw a figure in the helper process (matplotlib already imported there), or here when it is gone."""
        return self.start(fn, *args).result()

    def start(self, fn, *args) -> DrawnFigure:
        """Start drawing a figure in the helper process, so that the caller goes on meanwhile;
        ``.result()`` waits for it. Without a helper the figure is drawn at ``.result()``, here."""
        return DrawnFigure(self, fn, args, self._pool.submit(fn, *args) if self._pool is not None else None)

    def _drawn_here(self, fn, args):
        """The helper died under a figure: that figure, and every later one, drawn here."""
        self._pool = None
        return fn(*args)

    def close(self) -> None:
        """End the helper (it holds the caller's stdout: it must end first)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)  # the helper holds our stdout: it must end first
            self._pool = None

    def __enter__(self) -> FigureHelper:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
