"""Bode matrix of several FRF sets overlaid (raw or decoupled by a common decoupler)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..analysis._sets import SetDecoupling
from ._bode import BodeMatrixPlot, plot_bode_matrix
from ._text import plain

__all__ = ["plot_sets"]


def plot_sets(
    result: SetDecoupling,
    *,
    decoupled: bool = True,
    phase: bool = False,
    labels: Sequence[str] | None = None,
    fig: Any = None,
    title: str | None = None,
) -> BodeMatrixPlot:
    """Bode matrix of every set overlaid, decoupled by the common ``Ty``, ``Tu`` (or raw).

    Parameters
    ----------
    result : SetDecoupling
        From :func:`frfdecouple.decouple_sets` or the ``best`` of
        :func:`frfdecouple.robust_decouple_sets`.
    decoupled : bool
        Plot each set's decoupled plant ``pinv(Ty) H_s pinv(Tu)`` (default,
        diagonal panels shaded), or the raw sets.
    phase : bool
        Add a phase row under each magnitude row.
    labels : sequence of str, optional
        Legend labels, one per set; default the result's labels, the worst
        set marked.
    fig : matplotlib Figure, optional
        Figure to draw into (cleared).
    title : str, optional

    Returns
    -------
    BodeMatrixPlot
        ``figure``, ``axes`` and ``lines`` (one tuple per set).

    Raises
    ------
    TypeError
        When ``result`` is not a :class:`~frfdecouple.SetDecoupling`, or
        ``decoupled`` is not a bool.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import numpy as np
    >>> from frfdecouple import FRF, decouple_sets, plot_sets
    >>> f = np.linspace(1, 50, 60); s = 2j * np.pi * f
    >>> S = np.stack([1 / (s + 10), 1 / (s + 100)])
    >>> Ty, Tu = [[1, 0.3], [0.2, 1]], [[1, -0.4], [0.1, 1]]
    >>> H = np.einsum("im,mf,mj->ijf", Ty, S, Tu, optimize=True)
    >>> p = plot_sets(decouple_sets([FRF(f, H), FRF(f, 2 * H)]))
    >>> p.axes.shape, len(p.lines)
    ((2, 2), 2)
    """
    if not isinstance(result, SetDecoupling):
        raise TypeError(f"result must be a SetDecoupling, got {type(result).__name__}")
    if not isinstance(decoupled, (bool, np.bool_)):
        raise TypeError(f"decoupled must be True or False, got {decoupled!r}")
    if labels is None:
        labels = [plain(lab) + (" (worst)" if k == result.worst_set else "")
                  for k, lab in enumerate(result.labels)]
    frfs = list(result.decoupled if decoupled else result.frfs)
    if title is None:
        what = "decoupled by the common Ty, Tu" if decoupled else "raw"
        title = f"{result.n_sets} sets, {what}"
    return plot_bode_matrix(frfs, labels=labels, phase=phase, fig=fig,
                            emphasize_diagonal=decoupled, band=result.band, title=title)
