"""The result types of :func:`~frfdecouple.robust_decouple`: the candidate table and the choice."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._html import block, line_figure, table
from ..data import FRF
from ..interaction import criterion_values
from ..io import write_csv_rows, write_json
from ._result import Decoupling

__all__ = ["Candidate", "RobustResult"]


@dataclass(frozen=True)
class Candidate:
    """One row of the candidate table of :func:`robust_decouple`.

    Attributes
    ----------
    name : str
        ``"identity"``, ``"tensor/<strategy>"`` (GEVD start), ``"tensor/<strategy>#k"``
        (random restart ``k``), ``"svd@<f> Hz"``, ``"static@<f> Hz"`` or
        ``"refined (<start>)"``.
    strategy : str
        The weighting strategy, or ``"identity"``, ``"svd"``, ``"static"``,
        ``"refine"``.
    seed : int or None
        Solver seed of a tensor fit.
    median, p90 : float
        Median and 90th percentile of the criterion over the band (NaN when the
        candidate could not be computed).
    cond_Ty, cond_Tu : float
        Condition numbers of the unit-norm transforms in the search's
        equilibrated units (see :func:`robust_decouple`, Notes).
    rejected : str or None
        Why the candidate cannot be chosen (``None``: admissible).
    seconds : float
        Wall-clock time it took (informative only).
    Ty, Tu : ndarray or None
        Its transforms in the units of the data, normalised by the documented
        convention (``None`` when it could not be computed): ``apply(frf, Ty,
        Tu)`` reproduces it.
    """

    name: str
    strategy: str
    seed: int | None
    median: float
    p90: float
    cond_Ty: float
    cond_Tu: float
    rejected: str | None
    seconds: float
    Ty: np.ndarray | None = field(default=None, repr=False, compare=False)
    Tu: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def admissible(self) -> bool:
        """Whether it could be chosen (computed and not rejected)."""
        return self.rejected is None

    def to_dict(self) -> dict[str, Any]:
        """Flat, JSON-serialisable dictionary (non-finite floats as strings)."""
        return {
            "name": self.name, "strategy": self.strategy, "seed": self.seed,
            "median": _jf(self.median), "p90": _jf(self.p90),
            "cond_Ty": _jf(self.cond_Ty), "cond_Tu": _jf(self.cond_Tu),
            "rejected": self.rejected, "seconds": float(self.seconds),
        }


def _jf(x: float) -> float | str:
    return float(x) if math.isfinite(x) else str(float(x))


@dataclass(frozen=True)
class RobustResult:
    """The outcome of :func:`robust_decouple`.

    Attributes
    ----------
    best : Decoupling
        The chosen decoupling (``method = "robust"``); its
        ``diagnostics.notes`` say which candidate won and why, and
        ``options["chosen"]`` names it.
    candidates : tuple of Candidate
        Every candidate in the order tried (the refinement last); a per-entry
        weighted candidate over the search's budget is listed, not fitted,
        with the reason in ``rejected``.
    chosen : str
        Name of the chosen candidate.
    criterion : str
        The criterion (a key of ``MEASURES``), compared by its median over
        the band.
    band : tuple of float or None
        The band in Hz (edges inclusive); ``None``: every frequency.
    raw_median, raw_p90 : float
        The criterion of the raw plant over the band (NaN where the identity
        is not a candidate: a non-square plant, or a rank below the plant's
        size, where it is not defined).
    seconds : float
        Wall-clock time of the whole search.
    output_scaling, input_scaling : ndarray
        The diagonal equilibration ``D_out``, ``D_in`` the search worked in
        (the equilibrated plant is ``D_out H D_in``).
    blocks : BlockSuggestion or None
        With ``blocks="auto"``: the block structure suggested, with its
        evidence (``None`` otherwise, and where no structure could be
        suggested: a plant of one channel, a band too short for the block
        fits; ``block_reason`` says which).
    block_decoupling : BlockDecoupling or None
        The block decoupling, when it beat the diagonal result (see
        ``block_reason``).
    block_reason : str
        What ``blocks="auto"`` decided and why (empty without it).
    """

    best: Decoupling
    candidates: tuple[Candidate, ...]
    chosen: str
    criterion: str
    band: tuple[float, float] | None
    raw_median: float
    raw_p90: float
    seconds: float
    output_scaling: np.ndarray = field(repr=False)
    input_scaling: np.ndarray = field(repr=False)
    blocks: Any = field(default=None, repr=False)
    block_decoupling: Any = field(default=None, repr=False)
    block_reason: str = ""

    def candidate(self, name: str) -> Candidate:
        """The candidate called ``name``.

        The tensor candidates were called ``"cpd/<strategy>"`` in 0.1.0; that
        spelling still finds them, with a ``DeprecationWarning``.
        """
        if name.startswith("cpd/"):
            warnings.warn(f"candidate {name!r} is now called 'tensor/{name[4:]}'",
                          DeprecationWarning, stacklevel=2)
            name = "tensor/" + name[4:]
        for c in self.candidates:
            if c.name == name:
                return c
        raise KeyError(f"no candidate {name!r}; have {[c.name for c in self.candidates]}")

    @property
    def chosen_candidate(self) -> Candidate:
        """The row of the chosen candidate."""
        return self.candidate(self.chosen)

    def to_dicts(self) -> list[dict[str, Any]]:
        """The table as flat dictionaries (the CSV columns), with a ``chosen`` flag."""
        return [{**c.to_dict(), "chosen": c.name == self.chosen} for c in self.candidates]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable dictionary of the search (without the transforms' arrays)."""
        return {
            "criterion": self.criterion,
            "band": None if self.band is None else [float(self.band[0]), float(self.band[1])],
            "chosen": self.chosen,
            "raw": {"median": _jf(self.raw_median), "p90": _jf(self.raw_p90)},
            "seconds": float(self.seconds),
            "Ty": self.best.Ty.tolist(), "Tu": self.best.Tu.tolist(),
            "notes": list(self.best.diagnostics.notes),
            "candidates": self.to_dicts(),
        }

    def table(self) -> str:
        """Aligned text table of the candidates (``*`` marks the chosen one)."""
        head = ["", "candidate", "strategy", "seed", "med", "p90", "cond Ty", "cond Tu",
                "time s", "status"]
        rows = []
        for c in self.candidates:
            status = "ok" if c.rejected is None else f"rejected: {c.rejected}"
            rows.append([
                "*" if c.name == self.chosen else "", c.name, c.strategy,
                "-" if c.seed is None else str(c.seed),
                "-" if math.isnan(c.median) else f"{c.median:.4g}",
                "-" if math.isnan(c.p90) else f"{c.p90:.4g}",
                "-" if math.isnan(c.cond_Ty) else f"{c.cond_Ty:.3g}",
                "-" if math.isnan(c.cond_Tu) else f"{c.cond_Tu:.3g}",
                f"{c.seconds:.2f}", status,
            ])
        if not math.isnan(self.raw_median):
            rows.insert(0, ["", "(raw plant)", "-", "-", f"{self.raw_median:.4g}",
                            f"{self.raw_p90:.4g}", "1", "1", "-", "reference"])
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        left = {0, 1, 2, 9}

        def line(cells: Sequence[str]) -> str:
            return "  ".join(c.ljust(widths[i]) if i in left else c.rjust(widths[i])
                             for i, c in enumerate(cells)).rstrip()

        crit = f"{self.criterion} over " + (
            "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz")
        if self.criterion == "loops":  # scored on the whole grid, whatever the band
            bw = self.best.options.get("bandwidth")
            crit = f"loops at {bw:g} Hz: rho(E T~) over the whole grid"
        return "\n".join([f"candidates ({crit}; med = median):", line(head)]
                         + [line(r) for r in rows])

    def summary(self) -> str:
        """A readable report of the search: the candidate table, the choice and the notes.

        The same text as ``str(result)``.

        Examples
        --------
        >>> import numpy as np
        >>> from frfdecouple import FRF, robust_decouple
        >>> f = np.linspace(1.0, 50.0, 40)
        >>> s = np.stack([1 / (1 + 1j * f / 5), 1 / (1 + 1j * f / 30)])
        >>> M = np.array([[1.0, 0.3], [0.2, 1.0]])
        >>> H = np.einsum("im,mf,mj->ijf", M, s, M.T, optimize=True)
        >>> res = robust_decouple(FRF(f, H), restarts=0)
        >>> print(res.summary().splitlines()[0])
        candidates (interaction_bound over all frequencies; med = median):
        """
        c = self.chosen_candidate
        lines = [self.table(), f"chosen: {self.chosen} (median {c.median:.4g}, p90 {c.p90:.4g}); "
                 f"search took {self.seconds:.2f} s"]
        lines += [f"note: {n}" for n in self.best.diagnostics.notes]
        if self.block_reason:
            lines.append(f"note: {self.block_reason}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        """Notebook display: the choice, the candidate table and the criterion over the band."""
        c = self.chosen_candidate
        where = "all frequencies" if self.band is None else \
            f"{self.band[0]:g}-{self.band[1]:g} Hz"
        crit = f"median {self.criterion} over {where}"
        if self.criterion == "loops":  # scored on the whole grid, whatever the band
            crit = (f"loops at {self.best.options.get('bandwidth'):g} Hz: median rho(E T~) "
                    "over the whole grid")
        head = [["chosen", self.chosen], ["criterion", crit],
                ["chosen median / p90", f"{c.median:.4g} / {c.p90:.4g}"]]
        if not math.isnan(self.raw_median):
            head.append(["raw plant median / p90", f"{self.raw_median:.4g} / {self.raw_p90:.4g}"])
        head += [["note", n] for n in self.best.diagnostics.notes]

        def num(x: float, fmt: str) -> str:
            return "-" if math.isnan(x) else format(x, fmt)

        rows = [["*" if r.name == self.chosen else "", r.name, r.strategy,
                 "-" if r.seed is None else str(r.seed), num(r.median, ".4g"),
                 num(r.p90, ".4g"), num(r.cond_Ty, ".3g"), num(r.cond_Tu, ".3g"),
                 "ok" if r.rejected is None else f"rejected: {r.rejected}"]
                for r in self.candidates]
        cand = table(rows, header=["", "candidate", "strategy", "seed", "median", "p90",
                                   "cond Ty", "cond Tu", "status"], numeric_from=3)
        return block(f"RobustResult ({len(self.candidates)} candidates)",
                     table(head, numeric_from=2), cand, self._figure())

    def _figure(self) -> str:
        frf = self.best.frf
        mask = np.ones(frf.n_freq, bool) if self.band is None else frf.band_mask(*self.band)
        f = frf.freq[mask]
        # criterion="loops" has no per-frequency measure of its own here: rho(|E|), the
        # refinement's surrogate (criterion_values refused "loops" and the display failed)
        measure = "interaction_bound" if self.criterion == "loops" else self.criterion
        lines = {}
        if frf.n_out == frf.n_in == self.best.rank:
            lines["raw"] = criterion_values(FRF(f, frf.H[:, :, mask]), measure)
        G = self.best.decoupled.H[:, :, mask]
        lines[f"chosen: {self.chosen}"] = criterion_values(FRF(f, G), measure)
        lines = {k: v for k, v in lines.items() if np.any(np.isfinite(v) & (v > 0))}
        label = "rho(|E|)" if measure == "interaction_bound" else measure
        return line_figure(f, lines, ylabel=label) if lines else ""

    def to_csv(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write the candidate table as CSV (one line per candidate), atomically."""
        write_csv_rows(self.to_dicts(), path, force=force)

    def to_json(self, path: str | os.PathLike[str], *, force: bool = True) -> None:
        """Write :meth:`to_dict` as strict JSON (no NaN/Infinity literals), atomically."""
        write_json(self.to_dict(), path, force=force)
