"""Coverage-guided fuzzing of one input format with atheris (libFuzzer), structure-aware.

``python tests/fuzz/atheris_target.py FORMAT CORPUS_DIR -runs=N`` fuzzes
``frfdecouple``'s reader of FORMAT (a key of ``harness.FORMATS``): libFuzzer
keeps the inputs that reach new code (the library is instrumented), and its
mutations are :data:`harness.MUTATORS` applied to them, so the mutants keep
the format's structure. An input that makes a load raise anything but the
documented errors is a finding (libFuzzer writes it as ``crash-*`` and stops);
a crash or a hang (``-timeout``) kills this process, which ``fuzz_harness.py
--atheris`` runs in a child per format and restarts.
"""

from __future__ import annotations

import os
import random
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


class Finding(Exception):
    """A load raised an undocumented error or one not naming the file."""


def main() -> None:
    import atheris  # only here: importing this module (pytest's doctest collection) needs none

    sys.path.insert(0, str(HERE))
    import fuzz_harness as harness

    with atheris.instrument_imports(include=["frfdecouple"]):
        import frfdecouple as fd
        from frfdecouple.io._records import read_time_record

    fmt, corpus = sys.argv[1], Path(sys.argv[2])
    corpus.mkdir(parents=True, exist_ok=True)
    seeds = harness.write_seeds(Path(tempfile.mkdtemp()) / "seeds")
    (corpus / "seed").write_bytes(seeds[fmt].read_bytes())
    target = Path(tempfile.mkdtemp()) / f"input{harness.FORMATS[fmt]}"
    documented = (ValueError, TypeError, FileNotFoundError, IsADirectoryError)

    def one_input(data: bytes) -> None:
        target.write_bytes(data)
        try:
            if fmt == "json":
                fd.load_decoupling(target)
            elif fmt == "record_csv":
                read_time_record(target, u="u1", y="y1,y2", time="t",
                                 max_bytes=harness.FUZZ_MAX_BYTES)
            else:
                fd.load(target, max_bytes=harness.FUZZ_MAX_BYTES)
        except documented as exc:
            if type(exc) not in documented or target.name not in str(exc):
                raise Finding(f"{type(exc).__name__}: {exc}") from exc

    def mutator(data: bytes, max_size: int, seed: int) -> bytes:
        rng = random.Random(seed)
        try:
            out = harness.MUTATORS[fmt](data, rng)
        except Exception:  # a mutator expecting structure the corpus entry lost
            out = harness._bytes_mutate(data, rng)
        return out[:max_size]

    import warnings

    warnings.simplefilter("ignore")
    atheris.Setup([sys.argv[0], *sys.argv[3:], str(corpus)], one_input, custom_mutator=mutator)
    atheris.Fuzz()


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
