"""compare(): ordering on planted couplings, the table, exports, registry and errors."""

from __future__ import annotations

import csv
import dataclasses
import json

import numpy as np
import pytest

from frfdecouple import (
    FRF,
    Comparison,
    ComparisonRow,
    Decoupling,
    apply,
    compare,
    interaction_bound,
    interaction_summary,
)
from frfdecouple.analysis import _compare


def _siso(f: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    s = 2j * np.pi * f
    w = 2 * np.pi * fn
    return w**2 / (s**2 + 2 * zeta * w * s + w**2)


def _planted(seed: int, n: int = 3, n_freq: int = 300) -> tuple[FRF, np.ndarray, np.ndarray]:
    """Exact ``Ty diag(s) Tu`` with non-orthogonal, well-conditioned random mixing."""
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 300.0, n_freq)
    fn = np.geomspace(5.0, 120.0, n) * rng.uniform(0.9, 1.1, n)
    S = np.stack([_siso(f, fk, 0.05 + 0.1 * k) for k, fk in enumerate(fn)])
    Ty = np.eye(n) + 0.4 * rng.standard_normal((n, n))
    Tu = np.eye(n) + 0.4 * rng.standard_normal((n, n))
    return FRF(f, np.einsum("im,mf,mj->ijf", Ty, S, Tu)), Ty, Tu


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tensor_beats_svd_and_static_on_non_orthogonal_coupling(seed):
    frf, _, _ = _planted(seed)
    band = (2.0, 200.0)
    c = compare(frf, band=band)
    assert isinstance(c, Comparison)
    assert [r.method for r in c.rows] == ["tensor", "svd", "static", "none"]
    rho = {r.method: r.value("interaction_bound") for r in c.rows}
    # tensor: numerical precision; classical static decouplers: clearly coupled
    assert rho["tensor"] < 1e-9
    assert rho["svd"] > 1e-3 and rho["static"] > 1e-3
    assert rho["tensor"] < min(rho["svd"], rho["static"])
    assert c.best == "tensor"
    # the row agrees with an independent computation on the decoupled plant
    dec = c.results["tensor"]
    assert isinstance(dec, Decoupling) and dec.method == "tensor"
    np.testing.assert_allclose(
        rho["svd"], np.median(interaction_bound(c.results["svd"].decoupled.band(*band))),
        rtol=1e-12)
    assert c.raw is not None
    assert c.raw.stats["interaction_bound"].median == pytest.approx(rho["none"], rel=1e-12)


def test_default_at_is_geometric_centre_of_band_and_recorded():
    frf, _, _ = _planted(0)
    c = compare(frf, band=(4.0, 100.0), methods=("svd", "static"))
    centre = np.sqrt(frf.band(4.0, 100.0).freq[0] * frf.band(4.0, 100.0).freq[-1])
    assert c.at == frf.freq[np.argmin(np.abs(frf.freq - centre))]
    assert c.results["svd"].options["at_used"] == c.at
    assert c.results["static"].options["at_used"] == c.at
    c2 = compare(frf, at=50.0, methods=("svd",))
    assert c2.at == 50.0
    assert abs(c2.results["svd"].options["at_used"] - 50.0) < 1.5


def test_decouple_options_reach_the_tensor_method():
    frf, _, _ = _planted(1)
    c = compare(frf, methods=("tensor",), decouple_options={"rank": 2, "seed": 3})
    d = c.results["tensor"]
    assert d.rank == 2
    assert d.options.get("seed") == 3
    assert c.row("tensor").summary is not None and c.row("tensor").summary.n_freq == frf.n_freq


def test_criterion_selects_best_and_none_can_win():
    # A diagonal plant: "none" is already perfect; static inversion at 1 Hz keeps it diagonal.
    f = np.geomspace(1.0, 100.0, 80)
    H = np.zeros((2, 2, 80), complex)
    H[0, 0] = _siso(f, 5.0, 0.1)
    H[1, 1] = _siso(f, 40.0, 0.1)
    c = compare(FRF(f, H), methods=("none", "static"), criterion="offdiagonal_energy")
    assert c.criterion == "offdiagonal_energy"
    assert c.best == "none"  # tie at 0 goes to the earlier method
    assert "no decoupler beats the raw plant" in str(c)


def test_failed_method_gives_error_row_and_is_never_best():
    rng = np.random.default_rng(4)
    f = np.linspace(0.0, 10.0, 11)
    H = rng.standard_normal((3, 2, 1)) * (1 / (1 + 1j * f))[None, None, :]
    c = compare(FRF(f, H), methods=("static", "svd", "none"), at=0.0)
    static = c.row("static")
    assert static.summary is None and "square plant" in (static.error or "")
    assert np.isnan(static.value("interaction_bound"))
    assert "static" not in c.results
    assert c.best == "svd"
    assert "static: not run" in str(c)
    assert c.raw is None  # non-square raw plant


def test_table_text_and_exports(tmp_path):
    frf, _, _ = _planted(2)
    c = compare(frf, band=(2.0, 200.0))
    text = str(c)
    assert "band 2-200 Hz" in text and "best: tensor" in text
    for name in ("tensor", "svd", "static", "none"):
        assert name in c.table()
    assert f"{c.row('svd').value('interaction_bound'):.3g}" in c.table()

    out_csv = tmp_path / "cmp.csv"
    c.to_csv(out_csv)
    rows = list(csv.DictReader(out_csv.open()))
    assert [r["method"] for r in rows] == ["tensor", "svd", "static", "none"]
    assert float(rows[1]["interaction_bound_median"]) == pytest.approx(
        c.row("svd").value("interaction_bound"), rel=1e-12)
    assert {"cond_Ty", "cond_Tu", "seconds", "rga_number_p90", "dominant_fraction"} <= set(rows[0])

    out_json = tmp_path / "cmp.json"
    c.to_json(out_json)
    data = json.loads(out_json.read_text())
    assert data["best"] == "tensor" and data["band"] == [2.0, 200.0]
    assert data["rows"][0]["method"] == "tensor"
    assert data["raw"]["stats"]["interaction_bound"]["median"] == pytest.approx(
        c.raw.stats["interaction_bound"].median)

    with pytest.raises(FileExistsError, match="exists"):
        c.to_json(out_json, force=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        c.to_csv(tmp_path / "nope" / "x.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp.csv", "cmp.json"]  # no temp files


def test_comparison_is_frozen():
    frf, _, _ = _planted(0, n=2, n_freq=60)
    c = compare(frf, methods=("none",))
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.best = "x"  # type: ignore[misc]
    assert isinstance(c.rows[0], ComparisonRow)
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.rows[0].method = "x"  # type: ignore[misc]
    with pytest.raises(KeyError, match="no method 'svd'"):
        c.row("svd")


def test_warnings_are_captured_not_reissued():
    # SVD at a resonance of the coupling makes a nearly diagonal plant worse: warned in its row.
    f = np.geomspace(1.0, 200.0, 200)
    H = np.zeros((2, 2, f.size), complex)
    H[0, 0] = _siso(f, 8.0, 0.3)
    H[1, 1] = _siso(f, 80.0, 0.3)
    H[0, 1] = H[1, 0] = 0.05 * _siso(f, 20.0, 0.005)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = compare(FRF(f, H), at=20.0, methods=("static", "none"))
    assert any("less diagonally dominant" in w for w in c.row("static").warnings)
    assert c.best == "none"


def test_registry_is_extensible():
    def scaled(frf, *, band, at, options):
        return apply(frf, np.eye(frf.n_out), np.diag(np.arange(1.0, frf.n_in + 1)), band=band,
                     method="scaled")

    _compare.register_method("scaled", scaled)
    try:
        frf, _, _ = _planted(0, n=2, n_freq=60)
        c = compare(frf, methods=("none", "scaled"))
        # rho(|E|) is invariant to a diagonal input scaling
        assert c.row("scaled").value("interaction_bound") == pytest.approx(
            c.row("none").value("interaction_bound"), rel=1e-12)
    finally:
        del _compare.METHODS["scaled"]
    with pytest.raises(TypeError, match="func must be callable"):
        _compare.register_method("bad", 3)  # type: ignore[arg-type]


def test_compare_errors():
    frf, _, _ = _planted(0, n=2, n_freq=60)
    with pytest.raises(ValueError, match=r"unknown method\(s\) \['magic'\]; allowed"):
        compare(frf, methods=("none", "magic"))
    with pytest.raises(ValueError, match="at least one method"):
        compare(frf, methods=())
    with pytest.raises(ValueError, match="must not repeat"):
        compare(frf, methods=("none", "none"))
    with pytest.raises(ValueError, match="criterion must be one of"):
        compare(frf, criterion="mu")
    with pytest.raises(ValueError, match=r"pass band to compare\(band=...\)"):
        compare(frf, decouple_options={"band": (1, 2)})
    with pytest.raises(ValueError, match="lies outside the data"):
        compare(frf, band=(1000.0, 2000.0))
    with pytest.raises(ValueError, match="at must be >= 0"):
        compare(frf, at=-3.0)
    with pytest.raises(TypeError, match="frf must be an FRF"):
        compare(np.ones((2, 2, 4)))


def test_single_method_string_accepted():
    frf, _, _ = _planted(0, n=2, n_freq=60)
    c = compare(frf, methods="none")
    assert [r.method for r in c.rows] == ["none"]
    assert c.row("none").summary == interaction_summary(frf, _quiet=True)


# -- CLI -------------------------------------------------------------------------------
def test_cli_analyze_and_compare(tmp_path, cli):
    from frfdecouple import save

    frf, _, _ = _planted(0)
    save(frf, tmp_path / "plant.npz")
    done = cli("analyze", "plant.npz", "--band", "2", "200", "--json", "a.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    s = interaction_summary(frf, band=(2.0, 200.0))
    assert f"{s.stats['interaction_bound'].median:.4g}" in done.stdout
    assert json.loads((tmp_path / "a.json").read_text())["n_freq"] == s.n_freq

    done = cli("compare", "plant.npz", "--band", "2", "200", "--csv", "c.csv", "--json",
                "c.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    # the CLI compares the robust search too; on an exactly decouplable plant both it and the
    # plain tensor method reach the numerical floor
    assert "best: robust" in done.stdout or "best: tensor" in done.stdout
    rows = list(csv.DictReader((tmp_path / "c.csv").open()))
    assert [r["method"] for r in rows] == ["robust", "tensor", "svd", "static", "none"]
    assert float(rows[0]["interaction_bound_median"]) < 1e-9
    assert float(rows[1]["interaction_bound_median"]) < 1e-9
    assert min(float(r["interaction_bound_median"]) for r in rows[2:]) > 1e-3
    assert json.loads((tmp_path / "c.json").read_text())["best"] in ("robust", "tensor")

    # outputs are checked before anything is computed; no overwrite without --force
    again = cli("compare", "plant.npz", "--json", "c.json", "--methods", "none", cwd=tmp_path)
    assert again.returncode == 2 and "exists; pass --force" in again.stderr
    forced = cli("compare", "plant.npz", "--json", "c.json", "--methods", "none", "--at", "10",
                  "--force", cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert json.loads((tmp_path / "c.json").read_text())["best"] == "none"

    missing = cli("analyze", "nope.npz", cwd=tmp_path)
    assert missing.returncode == 2 and missing.stderr.startswith("error:")
    bad = cli("compare", "plant.npz", "--criterion", "mu", cwd=tmp_path)
    assert bad.returncode == 2 and "criterion must be one of" in bad.stderr
