"""Output files written whole or not at all: to a temporary beside the target, then
renamed into place, so a failure (a full disk, an interrupted plot) leaves nothing behind."""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


def atomic_write(path: str | Path, write) -> None:
    """Call ``write(temporary_path)``, then rename the temporary onto ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(suffix=path.suffix, dir=path.parent or ".")
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is for the temporary, not the file
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def pyplot():
    """matplotlib's pyplot on the Agg backend (no screen here), imported only when plotting."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def figure_suffixes() -> tuple[str, ...]:
    """The file suffixes a figure can be written to: every format matplotlib writes
    (.png, .svg, .pdf, .eps, .jpg, .tif, .webp, ...), but .pgf without a LaTeX to run it.
    Asked of matplotlib's base canvas, without pyplot, so checking a name costs little."""
    from matplotlib.backend_bases import FigureCanvasBase
    formats = set(FigureCanvasBase.get_supported_filetypes())
    if not any(shutil.which(tex) for tex in ("xelatex", "pdflatex", "lualatex")):
        formats.discard("pgf")
    return tuple(sorted(f".{f}" for f in formats))


def save_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """A matplotlib figure at ``path``, atomically, in the format its suffix names
    (figure_suffixes); the figure is closed."""
    form = Path(path).suffix.lower().lstrip(".")
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=form))
    finally:
        pyplot().close(fig)
