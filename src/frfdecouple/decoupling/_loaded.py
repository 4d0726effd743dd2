"""Decoupling results read back from a file: :class:`LoadedDecoupling`, :func:`load_decoupling`."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._html import block, matrix_table, table
from ..data import FRF, _coerce_frf
from ..io import read_result
from ._result import Decoupling, _fmt_matrix, apply, transform_inverse
from ._tensor import upgrade_solver_option

__all__ = ["LoadedDecoupling", "SetStatistics", "load_decoupling"]


@dataclass(frozen=True)
class SetStatistics:
    """The per-set figures of a decoupling of many sets, as its file stores them.

    Attributes
    ----------
    labels : tuple of str
        The sets' names, in the order of the other fields.
    median, p90 : ndarray, shape (n_sets,)
        Median and 90th percentile over the band of each set's ``rho(|E|)`` with the common
        transforms (``inf`` where a set's decoupled diagonal vanishes), read-only.
    worst_set : int
        Index of the set with the largest median.
    set_norms : ndarray, shape (n_sets,)
        Each set's ``||H_s||_F`` over the band (the weights of the joint fit), read-only.
    """

    labels: tuple[str, ...]
    median: np.ndarray
    p90: np.ndarray
    worst_set: int
    set_norms: np.ndarray

    def summary(self) -> str:
        """One line per set: its median and p90, the worst marked."""
        width = max(len(x) for x in self.labels)
        return "\n".join(
            f"  {'*' if k == self.worst_set else ' '} {label:<{width}}  median "
            f"{self.median[k]:.4g}  p90 {self.p90[k]:.4g}" for k, label in enumerate(self.labels))

    def __str__(self) -> str:
        return self.summary()


@dataclass(frozen=True)
class LoadedDecoupling:
    """A decoupling result read back from a file by :func:`load_decoupling`.

    Attributes
    ----------
    Ty : ndarray, shape (n_out, r)
    Tu : ndarray, shape (r, n_in)
        The real transforms, bit-identical to those saved.
    rel_error : float
    method : str
    options : dict
        The options as stored (JSON types: lists instead of arrays; objects
        such as a ``Butterworth`` weighting as their ``repr``). A tensor
        result's solver is ``options["solver"]`` also in files written before
        the option was renamed (they stored it as ``"method"``).
    diagnostics : dict
        ``Diagnostics.to_dict()`` as stored.
    band : tuple of float or None
    version : str
        frfdecouple version that wrote the file.
    frf_info : dict
        Shape, frequency range (Hz) and signal names of the decoupled FRF.
    siso : ndarray, shape (r, n_freq), or None
        SISO FRFs (NPZ results only).
    freq : ndarray or None
        Frequencies in Hz of ``siso`` and ``decoupled`` (NPZ results only).
    decoupled : FRF or None
        The decoupled plant (NPZ results only).
    path : str
        The file read.
    evaluated : Decoupling or None
        Only from the deprecated ``load_decoupling(path, frf)``: the stored
        transforms evaluated on ``frf`` (what that call returned before), the
        same as ``load_decoupling(path).apply(frf)``.
    sets : SetStatistics or None
        The per-set statistics of a decoupling of many sets (a ``frfdecouple-sets/1``
        file); ``None`` for other results.
    """

    Ty: np.ndarray
    Tu: np.ndarray
    rel_error: float
    method: str
    options: dict[str, Any]
    diagnostics: dict[str, Any]
    band: tuple[float, float] | None
    version: str
    frf_info: dict[str, Any] = field(repr=False)
    siso: np.ndarray | None = field(default=None, repr=False)
    freq: np.ndarray | None = field(default=None, repr=False)
    decoupled: FRF | None = field(default=None, repr=False)
    path: str = ""
    evaluated: Decoupling | None = field(default=None, repr=False)
    sets: SetStatistics | None = field(default=None, repr=False)

    @property
    def rank(self) -> int:
        """Number of decoupled channels ``r``."""
        return int(self.Ty.shape[1])

    @property
    def output_transform(self) -> np.ndarray:
        """``pinv(Ty)`` ``(r, n_out)``: sensors -> decoupled measurements."""
        return transform_inverse(self.Ty)

    @property
    def input_transform(self) -> np.ndarray:
        """``pinv(Tu)`` ``(n_in, r)``: decoupled controller outputs -> actuators."""
        return transform_inverse(self.Tu)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names of the decoupled FRF (``u1..`` when not stored)."""
        names = self.frf_info.get("inputs") or [f"u{j + 1}" for j in range(self.Tu.shape[1])]
        return tuple(str(n) for n in names)

    @property
    def outputs(self) -> tuple[str, ...]:
        """Output names of the decoupled FRF (``y1..`` when not stored)."""
        names = self.frf_info.get("outputs") or [f"y{i + 1}" for i in range(self.Ty.shape[0])]
        return tuple(str(n) for n in names)

    def apply(self, frf: Any) -> Decoupling:
        """The stored transforms evaluated on ``frf`` over the stored band.

        Parameters
        ----------
        frf : FRF or python-control FrequencyResponseData
            A plant with as many outputs and inputs as the stored result.

        Returns
        -------
        Decoupling
            :func:`frfdecouple.apply` of ``Ty``, ``Tu`` on ``frf``, labelled
            with the stored method.

        Raises
        ------
        ValueError
            When ``frf`` has another number of outputs or inputs.
        TypeError
            When ``frf`` is not an FRF (or python-control FRD).
        """
        target = _coerce_frf(frf)
        if (target.n_out, target.n_in) != (self.Ty.shape[0], self.Tu.shape[1]):
            raise ValueError(
                f"frf has {target.n_out} outputs x {target.n_in} inputs but the result in "
                f"{self.path!r} is for {self.Ty.shape[0]} x {self.Tu.shape[1]}"
            )
        return apply(target, self.Ty, self.Tu, band=self.band, method=self.method)

    def summary(self) -> str:
        """A readable multi-line report."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        lines = [
            f"Decoupling ({self.method}) read from {self.path!r} (frfdecouple {self.version}): "
            f"{self.Ty.shape[0]} outputs x {self.Tu.shape[1]} inputs -> {self.rank} channels, "
            f"band {band}",
            f"  relative reconstruction error: {self.rel_error:.3e}",
            "  Ty =", _fmt_matrix(self.Ty), "  Tu =", _fmt_matrix(self.Tu),
        ]
        if self.sets is not None:
            lines += [f"  {len(self.sets.labels)} sets, median rho(|E|) over the band "
                      "(* the worst):", self.sets.summary()]
        lines += [f"  WARNING: {w}" for w in self.diagnostics.get("warnings", [])]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def _repr_html_(self) -> str:
        """Notebook display: what the file holds and ``Ty``, ``Tu``."""
        band = "all frequencies" if self.band is None else f"{self.band[0]:g}-{self.band[1]:g} Hz"
        rows = [["file", self.path], ["written by", f"frfdecouple {self.version}"],
                ["channels", f"{self.Ty.shape[0]} outputs x {self.Tu.shape[1]} inputs -> "
                             f"{self.rank}"],
                ["band", band], ["relative reconstruction error", f"{self.rel_error:.3e}"]]
        rows += [["warning", w] for w in self.diagnostics.get("warnings", [])]
        ch = [f"c{m + 1}" for m in range(self.rank)]
        return block(f"LoadedDecoupling ({self.method})", table(rows, numeric_from=2),
                     matrix_table(self.Ty, self.outputs, ch, "Ty"),
                     matrix_table(self.Tu, ch, self.inputs, "Tu"))


def _upgrade_options(method: str, options: dict[str, Any]) -> dict[str, Any]:
    """Options of files written before ``method=`` (the solver) was renamed ``solver=``."""
    if method == "tensor":
        return upgrade_solver_option(options)
    inner = options.get("decouple_options")
    if method == "robust" and isinstance(inner, dict):
        return {**options, "decouple_options": upgrade_solver_option(inner)}
    return options


def _section(meta: dict[str, Any], key: str, path: str) -> dict[str, Any]:
    """The JSON object stored under ``key`` (absent or null: empty), refused when not an object."""
    value = meta.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{path!r}: {key!r} must be a JSON object, got {type(value).__name__}")
    return dict(value)


def load_decoupling(path: str | os.PathLike[str], frf: Any = None) -> LoadedDecoupling:
    """Read a decoupling result written by ``Decoupling.save`` or the CLI (JSON or NPZ).

    Parameters
    ----------
    path : path-like
        A ``.json`` or ``.npz`` result file.
    frf : FRF or python-control FrequencyResponseData, optional
        Deprecated: write ``load_decoupling(path).apply(frf)``, which returns
        the :class:`~frfdecouple.Decoupling` this argument used to return.
        Given, it issues a ``DeprecationWarning`` and the result's
        ``evaluated`` is that Decoupling (and ``siso``, ``freq``,
        ``decoupled`` are its, on ``frf``'s grid).

    Returns
    -------
    LoadedDecoupling
        A frozen record of what the file holds (``Ty``, ``Tu`` bit-identical
        to those saved); :meth:`LoadedDecoupling.apply` evaluates it on a
        plant.

    Raises
    ------
    ValueError
        For a file that is not a result file of this format, or (with
        ``frf``) a plant of another shape.
    FileNotFoundError
        For a missing file.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from frfdecouple import FRF, apply, load_decoupling
    >>> f = np.linspace(1.0, 10.0, 8)
    >>> H = np.zeros((2, 2, 8), complex); H[0, 0] = 1 / (1 + 1j * f); H[1, 1] = 2.0
    >>> dec = apply(FRF(f, H), np.eye(2), np.eye(2))
    >>> path = os.path.join(tempfile.mkdtemp(), "dec.json")
    >>> dec.save(path)
    >>> rec = load_decoupling(path)
    >>> bool(np.array_equal(rec.Ty, dec.Ty)), rec.method
    (True, 'user')
    >>> float(rec.apply(FRF(f, H)).rel_error)
    0.0
    """
    res = read_result(path)
    meta = res.meta
    method = str(meta["method"])
    rel_error = meta["rel_error"]
    if isinstance(rel_error, bool) or not isinstance(rel_error, (int, float)):
        raise ValueError(f"{res.path!r}: rel_error must be a number, got {rel_error!r}")
    sections = {key: _section(meta, key, res.path) for key in ("options", "diagnostics", "frf")}
    stats = res.sets  # a sets file's statistics, checked by the reader
    rec = LoadedDecoupling(
        Ty=res.Ty, Tu=res.Tu, rel_error=float(rel_error), method=method,
        options=_upgrade_options(method, sections["options"]),
        diagnostics=sections["diagnostics"], band=res.band,
        version=str(meta.get("version", "")), frf_info=sections["frf"],
        siso=res.siso, freq=res.freq, decoupled=res.decoupled, path=res.path,
        sets=None if stats is None else SetStatistics(**stats),
    )
    if frf is None:
        return rec
    warnings.warn(
        "load_decoupling(path, frf) is deprecated: use load_decoupling(path).apply(frf), which "
        "returns the Decoupling on frf (this call returns the LoadedDecoupling, with that "
        "Decoupling as .evaluated)", DeprecationWarning, stacklevel=2)
    dec = rec.apply(frf)
    return LoadedDecoupling(
        Ty=rec.Ty, Tu=rec.Tu, rel_error=rec.rel_error, method=rec.method, options=rec.options,
        diagnostics=rec.diagnostics, band=rec.band, version=rec.version, frf_info=rec.frf_info,
        siso=dec.siso, freq=dec.frf.freq, decoupled=dec.decoupled, path=rec.path, evaluated=dec,
        sets=rec.sets,
    )
