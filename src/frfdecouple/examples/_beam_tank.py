"""The measured beam-tank example: four 2x2 time records and the FRF estimated from them."""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from .._errors import check_int
from ..data._estimate import estimate_frf
from ..data._frf import FRF

__all__ = ["BeamTankRecords", "BeamTankRun", "beam_tank", "beam_tank_records", "RUNS",
           "BEAM_TANK_NPERSEG"]

logger = logging.getLogger(__name__)

#: The four runs, in the order of the shipped data.
RUNS = ("symexc_1", "symexc_2", "asymexc_1", "asymexc_2")
#: Excitation of each run: the sign pattern of the two piezo inputs.
EXCITATION = {"symexc": "symmetric", "asymexc": "antisymmetric"}
INPUTS = ("piezo1", "piezo2")
OUTPUTS = ("sensor1", "sensor2")
#: Default segment length of :func:`beam_tank` (16.384 s at 1 kHz, 0.061 Hz resolution).
BEAM_TANK_NPERSEG = 16384

#: SHA-256 of every original float64 array (C-order bytes) of the MATLAB files
#: of ``flavioluiz/MIMO-FRF`` (commit d66b3c4), written by ``tools/pack_beam_tank.py``.
SHA256 = {
    "symexc_1:times": "b250353c7888c7504f8be067950fb1564993e25eb68b3d4cee1ba1d6ac378d12",
    "symexc_1:inputvalues": "59f2a198dda8fe17356454f96fdf5a696387d933ff3ce8bfc730f4bf0c085ea0",
    "symexc_1:outputvalues": "56631778b37fbe48008e3b95e123923b748ebc43dec5f903efacefe05b1ccecd",
    "symexc_2:times": "b250353c7888c7504f8be067950fb1564993e25eb68b3d4cee1ba1d6ac378d12",
    "symexc_2:inputvalues": "59f2a198dda8fe17356454f96fdf5a696387d933ff3ce8bfc730f4bf0c085ea0",
    "symexc_2:outputvalues": "0de22d3c05e292f6806e41730c9e1377263b10dfbca555c9db44990d0e878b0f",
    "asymexc_1:times": "b250353c7888c7504f8be067950fb1564993e25eb68b3d4cee1ba1d6ac378d12",
    "asymexc_1:inputvalues": "f2976795db653a02e97ca5d7f82a9a48168ffc5058effbb2fdca23c4057a3590",
    "asymexc_1:outputvalues": "b69c7558f4b3c84c10a45f1295c031c20629e233c6dcf7d69a034ff27f5c6230",
    "asymexc_2:times": "b250353c7888c7504f8be067950fb1564993e25eb68b3d4cee1ba1d6ac378d12",
    "asymexc_2:inputvalues": "f2976795db653a02e97ca5d7f82a9a48168ffc5058effbb2fdca23c4057a3590",
    "asymexc_2:outputvalues": "ca6c2667352bd7d61933213bc7c464fecd5555ba6e9391f879ac28ce0586e584",
}


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class BeamTankRun:
    """One measured run: raw arrays exactly as recorded (read-only float64).

    Attributes
    ----------
    name : str
        ``"symexc_1"``, ``"symexc_2"``, ``"asymexc_1"`` or ``"asymexc_2"``.
    excitation : str
        ``"symmetric"`` (``u1 = u2``) or ``"antisymmetric"`` (``u1 = -u2``).
    times : ndarray, shape (120000,)
        Time stamps in seconds (one fewer than the samples: see the notes of
        :func:`beam_tank_records`).
    u : ndarray, shape (120001, 2)
        Piezo input voltages ``inputvalues`` (columns ``piezo1``, ``piezo2``).
    y : ndarray, shape (120001, 2)
        Sensor voltages ``outputvalues`` (columns ``sensor1``, ``sensor2``).
    """

    name: str
    excitation: str
    times: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)

    def __str__(self) -> str:
        return (f"BeamTankRun {self.name} ({self.excitation}): {self.u.shape[0]} samples of "
                f"2 inputs and 2 outputs")


@dataclass(frozen=True)
class BeamTankRecords:
    """The four measured beam-tank runs.

    Attributes
    ----------
    runs : tuple of BeamTankRun
        In the order ``symexc_1, symexc_2, asymexc_1, asymexc_2``.
    fs : float
        Sampling frequency in Hz, ``1 / (times[1] - times[0])`` (1000 Hz).
    inputs, outputs : tuple of str
        Channel names ``("piezo1", "piezo2")`` and ``("sensor1", "sensor2")``.
    """

    runs: tuple[BeamTankRun, ...]
    fs: float
    inputs: tuple[str, ...] = INPUTS
    outputs: tuple[str, ...] = OUTPUTS

    def run(self, name: str) -> BeamTankRun:
        """The run called ``name`` (one of :data:`RUNS`)."""
        for r in self.runs:
            if r.name == name:
                return r
        raise ValueError(f"no beam-tank run {name!r}; the runs are {list(RUNS)}")

    def experiments(
        self, names: Sequence[str] | None = None
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """``[(u, y), ...]`` of the named runs (default all), ready for :func:`estimate_frf`."""
        if names is not None and (isinstance(names, (str, bytes))
                                  or not hasattr(names, "__iter__")):
            # a string was iterated letter by letter: "no beam-tank run 's'"
            raise TypeError(f"names must be a sequence of run names, got {names!r}")
        chosen = self.runs if names is None else tuple(self.run(n) for n in names)
        return [(r.u, r.y) for r in chosen]

    def __str__(self) -> str:
        lines = [f"Beam-tank records, fs = {self.fs:g} Hz, inputs {list(self.inputs)}, "
                 f"outputs {list(self.outputs)}:"]
        lines += [f"  {r}" for r in self.runs]
        return "\n".join(lines)


def beam_tank_records() -> BeamTankRecords:
    """The raw measured time records of the beam-tank experiment (four runs).

    A flexible aluminium plate (about 1.36 m) carrying a water tank, driven by
    two piezoelectric patches and observed by two sensors, sampled at 1 kHz for
    120 s with a 12-bit card (outputs quantised in steps of 4.883 mV). Two runs
    excite the symmetric direction (``u1 = u2``) and two the antisymmetric one
    (``u1 = -u2``), each with a logarithmic sine sweep from about 0.1 to 300 Hz.

    Returns
    -------
    BeamTankRecords
        The arrays are bit-identical to the original MATLAB files.

    Notes
    -----
    Each original file has 120000 time stamps but 120001 samples; the sampling
    interval is ``times[1] - times[0]`` and the sample arrays are used as they
    are. The data ship inside the package (``examples/_data/beam_tank.npz``,
    lossless); nothing is downloaded or cached.

    Licence: BSD-2-Clause, copyright (c) 2015 Flávio Ribeiro; see
    ``examples/_data/BEAM_TANK_LICENSE`` and ``BEAM_TANK_README.md``.

    References
    ----------
    .. [1] F. Ribeiro, public repository ``flavioluiz/MIMO-FRF``, folder
       ``sample_data/``, commit d66b3c4cdbc2e08adaefd99aa60be2d146b71520 (2015).

    Examples
    --------
    >>> from frfdecouple.examples import beam_tank_records
    >>> rec = beam_tank_records()
    >>> rec.fs, [r.name for r in rec.runs]
    (1000.0, ['symexc_1', 'symexc_2', 'asymexc_1', 'asymexc_2'])
    >>> rec.run("asymexc_1").u.shape
    (120001, 2)
    """
    source = resources.files("frfdecouple.examples").joinpath("_data").joinpath("beam_tank.npz")
    with resources.as_file(source) as path, np.load(path, allow_pickle=False) as data:
        times = _readonly(np.ravel(data["times"]))
        runs = []
        for name in RUNS:
            exc = name.split("_")[0]
            runs.append(BeamTankRun(
                name=name, excitation=EXCITATION[exc], times=times,
                u=_readonly(data[f"inputvalues_{exc}"]), y=_readonly(data[f"outputvalues_{name}"]),
            ))
    fs = 1.0 / float(times[1] - times[0])
    logger.info("beam-tank records loaded: %d runs, fs = %g Hz", len(runs), fs)
    return BeamTankRecords(runs=tuple(runs), fs=fs)


def _sha256(rec: BeamTankRecords) -> dict[str, str]:
    """SHA-256 of every array as in the original files (for checking the shipped data)."""
    out = {}
    for r in rec.runs:
        for key, arr in (("times", r.times[None, :]), ("inputvalues", r.u),
                         ("outputvalues", r.y)):
            out[f"{r.name}:{key}"] = hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()
    return out


def beam_tank(*, nperseg: int = BEAM_TANK_NPERSEG, runs: Sequence[str] | None = None) -> FRF:
    """The 2x2 FRF of the measured beam-tank experiment, estimated from its time records.

    A multi-experiment H1 estimate (:func:`frfdecouple.estimate_frf`) over the
    chosen runs: the symmetric and the antisymmetric runs each excite one
    input direction, and summing their cross-spectra gives the full 2x2 FRF.

    Parameters
    ----------
    nperseg : int, optional
        Segment length in samples (default 16384: 16.4 s, a resolution of
        0.061 Hz). The lightest-damped modes of the plate (22.6 Hz, half-power
        width about 0.18 Hz, so a decay time of about 1.8 s) need segments many
        decay times long against leakage, and the 1-60 Hz band needs many bins
        near 1 Hz (16 below it); with 50 % overlap each 120 s run still gives
        13 segments (52 in all). Shorter segments (8192) average more and
        give a smaller random error but more leakage bias at the resonances.
    runs : sequence of str, optional
        Which runs to use (default all four, :data:`RUNS`); at least one
        symmetric and one antisymmetric run are needed.

    Returns
    -------
    FRF
        Inputs ``("piezo1", "piezo2")``, outputs ``("sensor1", "sensor2")``,
        frequencies ``k * 1000 / nperseg`` Hz up to 500 Hz, with ``std`` and
        ``coherence``. The sweep covers about 0.1-300 Hz; above it the estimate
        is noise. The repeats of each excitation agree to within a few per cent
        over 1-60 Hz, the band to decouple in.

    Notes
    -----
    Processing (all in :func:`~frfdecouple.estimate_frf`): the record mean of
    every channel is removed, the records are cut into Hann-windowed segments
    overlapping by half, and ``H = S_yu S_uu^-1`` is formed from the
    cross-spectra summed over all segments of all chosen runs. Nothing is
    cached; the estimate takes a fraction of a second.

    Licence of the data: BSD-2-Clause, copyright (c) 2015 Flávio Ribeiro (see
    :func:`beam_tank_records`).

    References
    ----------
    .. [1] F. Ribeiro, public repository ``flavioluiz/MIMO-FRF``, folder
       ``sample_data/``, commit d66b3c4cdbc2e08adaefd99aa60be2d146b71520 (2015).
    .. [2] J. S. Bendat and A. G. Piersol, *Random Data*, 4th ed., Wiley,
       2010, ch. 7 and 9 (multiple-input H1 estimation and its errors).

    Examples
    --------
    >>> from frfdecouple.examples import beam_tank
    >>> frf = beam_tank()
    >>> frf.n_out, frf.n_in, frf.inputs, frf.outputs
    (2, 2, ('piezo1', 'piezo2'), ('sensor1', 'sensor2'))
    >>> frf.band(1.0, 60.0).n_freq
    967
    """
    nperseg = check_int(nperseg, "nperseg", minimum=16, maximum=120001)
    if runs is not None:
        if isinstance(runs, str):
            raise TypeError(f"runs must be a sequence of run names, got the string {runs!r}")
        if not hasattr(runs, "__iter__"):
            raise TypeError(f"runs must be a sequence of run names, got {runs!r}")
        names = tuple(runs)
        if not names:  # it said "excite only the no input direction"
            raise ValueError(
                f"runs is empty; a 2x2 FRF needs at least one symmetric (symexc_*) and one "
                f"antisymmetric (asymexc_*) run, from {list(RUNS)}")
        unknown = [n for n in names if n not in RUNS]
        if unknown:
            raise ValueError(f"unknown beam-tank run(s) {unknown}; the runs are {list(RUNS)}")
        if len(set(names)) != len(names):
            raise ValueError(f"runs must not repeat a run, got {list(names)}")
        kinds = {n.split("_")[0] for n in names}
        if kinds != {"symexc", "asymexc"}:
            raise ValueError(
                f"runs {list(names)} excite only the {EXCITATION[kinds.pop()] if kinds else 'no'} "
                "input direction; a 2x2 FRF needs at least one symmetric (symexc_*) and one "
                "antisymmetric (asymexc_*) run"
            )
    else:
        names = RUNS
    rec = beam_tank_records()
    frf = estimate_frf(rec.experiments(names), rec.fs, nperseg=nperseg)
    return frf.replace(inputs=rec.inputs, outputs=rec.outputs)
