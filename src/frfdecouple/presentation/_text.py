"""Text that matplotlib must draw as it is (signal names and file names from the data)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["plain", "closed_on_error"]


def plain(text: object) -> str:
    """``text`` with every ``$`` escaped, so that matplotlib draws it literally.

    matplotlib reads a string with an even number of unescaped ``$`` as mathtext: a
    signal name such as ``F$1`` beside ``x$`` in one panel title was typeset (or, for
    ``a$^$``, refused with a parse error when the figure was drawn). Names that come
    from the data are labels, never formulas. ``\\$`` is drawn as ``$`` by matplotlib.
    """
    return str(text).replace("$", r"\$")


@contextmanager
def closed_on_error(fig: Any, created: bool) -> Iterator[None]:
    """Close ``fig`` (a pyplot figure this call created) when drawing into it fails, so
    that a refused plot leaves no open figure behind (``plt.get_fignums()``)."""
    try:
        yield
    except BaseException:
        if created:
            import matplotlib.pyplot as plt

            plt.close(fig)
        raise
