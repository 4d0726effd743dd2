"""decouple_many: serial, local processes and a dask.distributed LocalCluster (issue 15).

The cluster tests start their own ``LocalCluster(n_workers=2, processes=True,
host="127.0.0.1")``. Without ``distributed`` they skip, unless the variable
``FRFDECOUPLE_REQUIRE_DASK=1`` is set (CI), which makes them fail instead.
See [method, section 10](../docs/method.md#10-many-sets).
"""

from __future__ import annotations

import csv
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd
from frfdecouple.examples import paper_example, planted_system

HAVE_DASK = importlib.util.find_spec("distributed") is not None
REQUIRE_DASK = os.environ.get("FRFDECOUPLE_REQUIRE_DASK") == "1"


def _need_dask() -> None:
    if not HAVE_DASK:
        if REQUIRE_DASK:
            pytest.fail("FRFDECOUPLE_REQUIRE_DASK=1 but dask.distributed is not installed "
                        "(pip install -e '.[test]')")
        pytest.skip("dask.distributed is not installed")


def _plants(n: int = 4) -> list[fd.FRF]:
    return [planted_system(3, n_freq=300, noise=0.01, seed=k).frf for k in range(n)]


def _same(a: fd.BatchResult, b: fd.BatchResult) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.item == y.item and x.error == y.error and x.chosen == y.chosen
        if x.decoupling is not None and y.decoupling is not None:
            assert np.array_equal(x.decoupling.Ty, y.decoupling.Ty)
            assert np.array_equal(x.decoupling.Tu, y.decoupling.Tu)
            assert np.array_equal(x.decoupling.siso, y.decoupling.siso)
            assert x.median_after == y.median_after and x.p90_after == y.p90_after


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    d = tmp_path_factory.mktemp("batch")
    paths = []
    for k, frf in enumerate(_plants(3)):
        p = d / f"plant{k}.npz"
        fd.save(frf, p)
        paths.append(str(p))
    bad = d / "corrupt.npz"
    bad.write_bytes(b"this is not an npz file")
    paths.insert(1, str(bad))
    return paths


@pytest.fixture(scope="module")
def serial(files: list[str]) -> fd.BatchResult:
    return fd.decouple_many(files, method="tensor", max_workers=0)


def test_serial_run_with_error_entry(serial: fd.BatchResult, files: list[str]) -> None:
    assert [r.item for r in serial] == files  # input order
    assert [r.ok for r in serial] == [True, False, True, True]
    bad = serial[1]
    assert bad.decoupling is None and "corrupt.npz" in (bad.error or "")
    assert len(serial.errors) == 1 and serial.runner == "serial"
    good = serial[0]
    assert good.median_after < good.median_before and good.chosen == "tensor"
    assert good.worker.endswith(f":{os.getpid()}")
    text = serial.summary()
    assert "1 error(s)" in text and "error:" in text


def test_matches_a_direct_call(serial: fd.BatchResult, files: list[str]) -> None:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        d = fd.decouple(fd.load(files[0]))
    assert np.array_equal(d.Ty, serial[0].decoupling.Ty)


def test_local_processes_equal_serial(serial: fd.BatchResult, files: list[str]) -> None:
    run = fd.decouple_many(files, method="tensor", max_workers=2)
    _same(serial, run)
    assert run.runner == "processes (2)"
    assert all(not w.endswith(f":{os.getpid()}") for w in run.workers)


def test_frf_items_robust_and_progress() -> None:
    seen: list[tuple[int, int]] = []
    run = fd.decouple_many([paper_example(n_freq=200).frf], method="robust",
                           options={"band": (2.0, 200.0), "refine": False}, max_workers=0,
                           progress=lambda done, total, item: seen.append((done, total)))
    assert seen == [(1, 1)] and run[0].item == "item 0" and run[0].ok
    assert run[0].chosen is not None and run[0].chosen.startswith("tensor/")


def test_plant_that_cannot_be_decoupled_is_an_error_entry() -> None:
    f = np.linspace(1, 10, 20)
    zero = fd.FRF(f, np.zeros((2, 2, 20)))
    run = fd.decouple_many([paper_example(n_freq=100).frf, zero], method="tensor",
                           max_workers=0)
    assert run[0].ok and not run[1].ok and "ValueError" in (run[1].error or "")


def test_csv(serial: fd.BatchResult, tmp_path: Path) -> None:
    serial.to_csv(tmp_path / "summary.csv")
    rows = list(csv.DictReader((tmp_path / "summary.csv").open()))
    assert [r["item"] for r in rows] == [r.item for r in serial]
    assert set(rows[0]) >= {"item", "method", "chosen", "median_before", "p90_before",
                            "median_after", "p90_after", "cond_Ty", "cond_Tu", "seconds",
                            "error"}
    assert rows[1]["error"].startswith("ValueError") or rows[1]["error"]
    assert float(rows[0]["median_after"]) == pytest.approx(serial[0].median_after)


def test_blas_difference_is_warned() -> None:
    from frfdecouple.analysis._batch import _blas_warnings

    item = fd.decouple_many([paper_example(n_freq=100).frf], method="tensor", max_workers=0)[0]
    assert _blas_warnings([item]) == []
    other = type(item)(**{**item.__dict__, "blas": "openblas 0.0 OtherCPU", "worker": "w9"})
    (msg,) = _blas_warnings([item, other])
    assert "worker w9 runs 'openblas 0.0 OtherCPU'" in msg and "bit-identical" in msg


def test_errors() -> None:
    frf = paper_example(n_freq=100).frf
    with pytest.raises(TypeError, match="items must be a sequence"):
        fd.decouple_many(frf)
    with pytest.raises(TypeError, match=r"items\[1\] must be an FRF or a path"):
        fd.decouple_many([frf, 3])
    with pytest.raises(ValueError, match="method must be one of"):
        fd.decouple_many([frf], method="magic")
    with pytest.raises(ValueError, match=r"options \['bogus'\] are not options of method 'tensor'"):
        fd.decouple_many([frf], method="tensor", options={"bogus": 1})
    with pytest.raises(ValueError, match="max_workers must be >= 0"):
        fd.decouple_many([frf], max_workers=-1)
    with pytest.raises(TypeError, match="client must be a dask.distributed.Client"):
        fd.decouple_many([frf], client=object())
    with pytest.raises(TypeError, match="progress must be callable"):
        fd.decouple_many([frf], progress=3)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def cluster():  # type: ignore[no-untyped-def]
    _need_dask()
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, processes=True, host="127.0.0.1", threads_per_worker=1,
                      dashboard_address=None) as c, Client(c) as client:
        yield c, client


@pytest.mark.slow
def test_dask_cluster_equals_serial(cluster, serial: fd.BatchResult, files: list[str]) -> None:  # type: ignore[no-untyped-def]
    c, client = cluster
    run = fd.decouple_many(files, method="tensor", client=client)
    _same(serial, run)
    addresses = set(c.scheduler_info["workers"])
    assert {r.worker for r in run} <= addresses  # every item ran on a cluster worker
    assert run.runner.startswith("dask tcp://127.0.0.1")
    assert len(run.errors) == 1 and "corrupt.npz" in (run[1].error or "")


@pytest.mark.slow
def test_cli_batch_on_the_cluster(cluster, files: list[str], tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from frfdecouple.cli import main

    c, _ = cluster
    out = tmp_path / "out"
    good = [f for f in files if "corrupt" not in f]
    assert main(["batch", *good, "--out", str(out), "--scheduler", c.scheduler_address,
                 "--method", "cpd"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "plant0.json", "plant1.json", "plant2.json", "summary.csv"]
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert {r["worker"] for r in rows} <= set(c.scheduler_info["workers"])
    loaded = fd.load_decoupling(out / "plant0.json")
    direct = fd.decouple_many([good[0]], method="tensor", max_workers=0)[0].decoupling
    assert np.array_equal(loaded.Ty, direct.Ty)
