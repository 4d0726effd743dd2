"""The documentation says what the code does: the README's snippets and command lines, the
options the pages name, the formulas and constants of ``docs/method.md``, the layouts of
``docs/formats.md`` and the numpydoc sections of the public docstrings.

Each test pins a claim a user reads (README, ``docs/method.md``, ``docs/formats.md``, the
CLI's ``--help``, the API pages built from the docstrings) to what the code computes now, so
that a change of behaviour without a change of the text (or the reverse) fails here.
"""

from __future__ import annotations

import argparse
import inspect
import json
import re
import shlex
import warnings
from pathlib import Path

import numpy as np
import pytest

import frfdecouple as fd

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
METHOD = ROOT / "docs" / "method.md"
FORMATS = ROOT / "docs" / "formats.md"
#: Hand-written pages whose command lines and option names are checked.
PAGES = (README, METHOD, FORMATS, ROOT / "CONTRIBUTING.md", ROOT / "docs" / "index.md")
#: Options the pages name that belong to other tools (pytest).
OTHER_TOOLS = {"--strict-markers"}


def _blocks(page: Path, lang: str) -> list[str]:
    """The fenced code blocks of ``page`` in language ``lang``."""
    return re.findall(rf"^```{lang}\n(.*?)^```", page.read_text(encoding="utf-8"), re.S | re.M)


# -- the command line as documented ------------------------------------------------------------

def _subparsers() -> dict[str, argparse.ArgumentParser]:
    from frfdecouple.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _options(p: argparse.ArgumentParser) -> set[str]:
    return {s for a in p._actions for s in a.option_strings}


def _readme_commands() -> list[list[str]]:
    """Every ``frfdecouple ...`` command of the README's bash blocks, continuation lines joined
    and comments removed."""
    out = []
    for block in _blocks(README, "bash"):
        text = re.sub(r"\\\n\s*", " ", block)
        for line in text.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip()
            if line.startswith("frfdecouple "):
                out.append(shlex.split(line)[1:])
    return out


def test_readme_commands_use_existing_commands_and_options():
    commands = _readme_commands()
    assert len(commands) >= 14, commands  # the README's command-line section is all there
    subs = _subparsers()
    for argv in commands:
        assert argv[0] in subs, f"README runs an unknown command: frfdecouple {' '.join(argv)}"
        known = _options(subs[argv[0]])
        unknown = [a for a in argv[1:] if a.startswith("-") and not _number(a) and a not in known]
        assert not unknown, f"frfdecouple {' '.join(argv)}: no such option(s) {unknown}"
        # and argparse accepts the whole line as written
        subs[argv[0]].parse_args(argv[1:])


def _number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_every_option_the_pages_name_exists():
    """A ``--option`` in backticks on a hand-written page is an option of some command."""
    every = set().union(*(_options(p) for p in _subparsers().values()))
    every |= {"--help", "--version"}
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        named = set(re.findall(r"`(--[a-z][a-z-]*)", text))
        missing = sorted(named - every - OTHER_TOOLS)
        assert not missing, f"{page.name} names options no command has: {missing}"


def test_every_option_has_a_help_text():
    """Every option and argument of every command says what it does in ``--help``."""
    for name, p in _subparsers().items():
        for action in p._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            label = "/".join(action.option_strings) or action.dest
            assert action.help and action.help != argparse.SUPPRESS, f"{name} {label}: no help"


def test_every_help_example_parses():
    """The examples in each command's ``--help`` epilog are accepted by its parser."""
    subs = _subparsers()
    for name, p in subs.items():
        epilog = re.sub(r"\\\n\s*", " ", p.epilog or "")
        for line in epilog.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith(f"frfdecouple {name} "):
                p.parse_args(shlex.split(line)[2:])


@pytest.fixture(scope="module")
def plant_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``plant.npz`` (the published 2x2 simulation) in a fresh folder."""
    folder = tmp_path_factory.mktemp("readme")
    fd.save(fd.examples.paper_example(n_freq=400).frf, folder / "plant.npz")
    return folder


def test_readme_decouple_export_loops_run_as_shown(cli, plant_dir):
    """The README's decouple / export / loops lines write what the text says they write."""
    commands = _readme_commands()
    dec = next(a for a in commands if a[0] == "decouple" and "--transforms" in a)
    assert "--decoupled" in dec and "--json" in dec
    # --plot is tested with the plots; here the files the text promises, without the figure
    k = dec.index("--plot")
    r = cli(*(dec[:k] + dec[k + 2:]), cwd=plant_dir)
    assert r.returncode == 0, r.stderr
    assert "Decoupling (robust)" in r.stdout and "candidates" in r.stdout
    for name in ("result.json", "axis_Ty.csv", "axis_Tu.csv", "axis_Ty_pinv.csv",
                 "axis_Tu_pinv.csv", "siso.mat"):
        assert (plant_dir / name).is_file(), name
        assert f"wrote {name}" in r.stderr
    # "an existing file is never overwritten without --force"
    again = cli(*(dec[:k] + dec[k + 2:]), cwd=plant_dir)
    assert again.returncode == 2 and again.stderr.startswith("error: ")
    assert "--force" in again.stderr
    # `frfdecouple export result.json axis  # axis_Ty.csv, axis_Tu.csv, axis_*_pinv.csv`
    exp = next(a for a in commands if a[0] == "export")
    r = cli(*exp[:-1], "axis2", cwd=plant_dir)
    assert r.returncode == 0, r.stderr
    Ty, Tu = fd.load_transforms(plant_dir / "axis2")
    saved = fd.load_decoupling(plant_dir / "result.json")
    assert np.array_equal(Ty, saved.Ty) and np.array_equal(Tu, saved.Tu)
    # `frfdecouple loops ... --controllers ctrl.json`: JSON and CSV, verdict on stdout, status 0
    loops = next(a for a in commands if a[0] == "loops")
    k = loops.index("--plot")
    r = cli(*(loops[:k] + loops[k + 2:]), cwd=plant_dir)
    assert r.returncode == 0, r.stderr
    assert re.search(r"^Verdict: (certified|stable but not certified|unstable|undetermined)",
                     r.stdout, re.M), r.stdout
    assert (plant_dir / "ctrl.json").is_file() and (plant_dir / "ctrl.csv").is_file()


def test_estimate_reads_mat_v4_as_its_help_says(cli, tmp_path):
    """``estimate --help``: "a MAT-file (v4 to v7.3)"; a v4 record is read."""
    import scipy.io

    help_text = _subparsers()["estimate"].format_help()
    assert "v4 to v7.3" in " ".join(help_text.split())
    rng = np.random.default_rng(0)
    u = rng.standard_normal((4096, 2))
    y = u @ np.array([[1.0, 0.2], [0.1, 1.0]]).T
    scipy.io.savemat(tmp_path / "run.mat", {"u": u, "y": y}, format="4")
    r = cli("estimate", "run.mat", "--u", "u", "--y", "y", "--fs", 1000, "-o", "frf.npz",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    frf = fd.load(tmp_path / "frf.npz")
    # --nperseg's default: the largest power of two not above an eighth of the record (512)
    assert "not above an eighth" in " ".join(help_text.split())
    assert frf.freq[0] == 1000.0 / 512
    np.testing.assert_allclose(frf.H[:, :, 1:-1].real.mean(axis=2), [[1.0, 0.2], [0.1, 1.0]],
                               atol=1e-9)


# -- the README's Python ------------------------------------------------------------------------

def test_readme_quick_start_runs(tmp_path, monkeypatch):
    """The Quick start block runs as written and prints what its comments promise."""
    import matplotlib

    matplotlib.use("Agg")
    block = _blocks(README, "python")[0]
    assert "fd.examples.paper_example()" in block
    monkeypatch.chdir(tmp_path)
    printed: list[str] = []
    env = {"print": lambda *a: printed.append(" ".join(str(x) for x in a))}
    exec(compile(block, "README.md", "exec"), env)  # noqa: S102 - the README's own code
    summary, table = printed
    assert summary.startswith("Decoupling (tensor): 2 outputs x 2 inputs -> 2 channels")
    for word in ("Ty =", "Tu =", "relative reconstruction error", "cond(Ty)"):
        assert word in summary
    assert table.split()[:4] == ["measure", "median", "p90", "max"]
    assert json.loads((tmp_path / "result.json").read_text())["format"] == "frfdecouple-result/1"
    assert (tmp_path / "bode.png").read_bytes()[:4] == b"\x89PNG"
    d = env["d"]
    # "rank = min(n_out, n_in)"; G "nearly diagonal"
    assert d.rank == 2 and np.median(fd.interaction_bound(env["G"])) < 1e-12


def test_readme_blocks_snippet_names_exist():
    """The names the other README snippets use are public, with the keywords they pass."""
    import ast

    calls = 0
    for block in _blocks(README, "python"):
        for node in ast.walk(ast.parse(block)):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "fd"):
                continue
            name = node.func.attr
            assert hasattr(fd, name), f"README uses fd.{name}, which is not public"
            params = inspect.signature(getattr(fd, name)).parameters
            for kw in node.keywords:
                assert kw.arg in params, f"README passes {kw.arg}= to fd.{name}, which has none"
            calls += 1
    assert calls >= 10


# -- docs/method.md: formulas and conventions -------------------------------------------------

def _plant(n_out: int, n_in: int, seed: int = 0, n_freq: int = 40) -> fd.FRF:
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((n_out, n_in, n_freq)) + 1j * rng.standard_normal((n_out, n_in, n_freq))
    return fd.FRF(np.linspace(1.0, 100.0, n_freq), H)


def test_method_2x2_interaction_bound_formula():
    """Section 2: for a 2x2 plant ``rho(|E|) = sqrt(|g12 g21| / |g11 g22|)``."""
    frf = _plant(2, 2)
    H = frf.H
    expected = np.sqrt(np.abs(H[0, 1] * H[1, 0]) / np.abs(H[0, 0] * H[1, 1]))
    np.testing.assert_allclose(fd.interaction_bound(frf), expected, rtol=1e-13)


def test_method_interaction_bound_is_the_perron_root_and_scale_invariant():
    """Section 6: ``rho(|E|)``, ``|E_ij| = |G_ij| / |G_jj|``, unchanged by diagonal scalings."""
    frf = _plant(3, 3, seed=1)
    H = frf.H
    E = np.abs(H) / np.abs(np.einsum("iif->if", H))[None, :, :]
    E[np.arange(3), np.arange(3)] = 0.0
    expected = np.abs(np.linalg.eigvals(np.moveaxis(E, -1, 0))).max(axis=1)
    rho = fd.interaction_bound(frf)
    np.testing.assert_allclose(rho, expected, rtol=1e-10)
    D1, D2 = np.array([1e3, 1.0, 1e-2]), np.array([5.0, 1e-4, 1.0])
    scaled = fd.FRF(frf.freq, D1[:, None, None] * H * D2[None, :, None])
    np.testing.assert_allclose(fd.interaction_bound(scaled), rho, rtol=1e-10)


def test_method_rga_sums():
    """Section 6: a square RGA's rows and columns sum to 1; a non-square one only its
    ``min(n_out, n_in)`` sums over the longer dimension (rows of a wide plant, columns of a
    tall one)."""
    sq = fd.rga(_plant(3, 3))
    np.testing.assert_allclose(sq.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(sq.sum(axis=1), 1.0, atol=1e-12)
    wide, tall = fd.rga(_plant(2, 3)), fd.rga(_plant(3, 2))
    assert wide.shape == (2, 3, 40) and tall.shape == (3, 2, 40)
    np.testing.assert_allclose(wide.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(tall.sum(axis=0), 1.0, atol=1e-12)
    assert np.abs(wide.sum(axis=0) - 1.0).max() > 0.1   # the other sums are not 1
    assert np.abs(tall.sum(axis=1) - 1.0).max() > 0.1
    # the RGA number is sum |Lambda - I| (square plants)
    frf = _plant(3, 3, seed=2)
    L = fd.rga(frf)
    np.testing.assert_allclose(fd.rga_number(frf),
                               np.abs(L - np.eye(3)[:, :, None]).sum(axis=(0, 1)), rtol=1e-12)


def test_method_normalisation_convention():
    """Section 2 and the README: unit-norm columns of ``Ty`` and rows of ``Tu``, matched entries
    positive, ``G = pinv(Ty) H pinv(Tu)``, and a diagonal ``H`` gives ``Ty = Tu = I``."""
    ex = fd.examples.paper_example(n_freq=300)
    d = fd.decouple(ex.frf)
    np.testing.assert_allclose(np.linalg.norm(d.Ty, axis=0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(d.Tu, axis=1), 1.0, rtol=1e-14)
    assert np.all(np.diag(d.Ty) > 0) and np.all(np.diag(d.Tu) > 0)
    G = np.einsum("ij,jkf,kl->ilf", np.linalg.pinv(d.Ty), ex.frf.H, np.linalg.pinv(d.Tu),
                  optimize=True)
    np.testing.assert_allclose(d.decoupled.H, G, rtol=1e-12, atol=1e-15)
    H = np.zeros((2, 2, ex.frf.freq.size), complex)
    H[0, 0], H[1, 1] = ex.siso
    diag = fd.decouple(fd.FRF(ex.frf.freq, H))
    np.testing.assert_allclose(diag.Ty, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(diag.Tu, np.eye(2), atol=1e-12)


def test_method_units_hz_and_rad_per_s():
    """README and method: Hz in the API; ``FRF.omega`` and python-control in rad/s; the
    integrator factor ``(j 2 pi f)^p``."""
    from frfdecouple.preprocessing import integrator_factor

    f = np.array([0.5, 1.0, 10.0])
    frf = fd.FRF(f, np.ones((1, 1, 3), complex))
    np.testing.assert_allclose(frf.omega, 2 * np.pi * f, rtol=1e-15)
    np.testing.assert_allclose(integrator_factor(f, 2), (2j * np.pi * f) ** 2, rtol=1e-15)
    pytest.importorskip("control")
    np.testing.assert_allclose(frf.to_control().omega, 2 * np.pi * f, rtol=1e-15)
    np.testing.assert_allclose(fd.FRF.from_control(frf.to_control()).freq, f, rtol=1e-15)


def test_method_butterworth_weighting_is_the_analogue_band_pass():
    """Section 3: the weight is the magnitude of an analogue Butterworth band-pass (edges in
    Hz)."""
    import scipy.signal

    from frfdecouple.preprocessing import frequency_weight

    f = np.logspace(-1, 3, 120)
    w = frequency_weight(f, fd.Butterworth(order=5, low=0.5, high=60.0))
    b, a = scipy.signal.butter(5, [2 * np.pi * 0.5, 2 * np.pi * 60.0], btype="band", analog=True)
    h = scipy.signal.freqs(b, a, worN=2 * np.pi * f)[1]
    np.testing.assert_allclose(np.abs(w), np.abs(h), rtol=1e-10, atol=1e-14)


def test_method_loop_certificate_formulas():
    """Section 8: ``K = pinv(Tu) diag(k) pinv(Ty)``, ``(E T~)_ij = lam_ij / (1 + lam_jj)``,
    ``rho(|E| |T~|)``, ``t_max`` and ``rho(E) <= mu(E) <= rho(|E|)`` (exact for 2x2)."""
    ex = fd.examples.paper_example(n_freq=600)
    d = fd.svd_decouple(ex.frf, 10.0)        # a coupled decoupling: E is not zero
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        design = fd.design_loops(d, bandwidth=20.0)
    chk = fd.check_loops(ex.frf, design)
    K = np.einsum("ij,jf,jk->ikf", np.linalg.pinv(d.Tu), design.diagonal, np.linalg.pinv(d.Ty),
                  optimize=True)
    np.testing.assert_allclose(design.K.H, K, rtol=1e-12, atol=1e-12 * np.abs(K).max())
    G = d.decoupled.H
    Lam = G * design.diagonal[None, :, :]
    dl = np.einsum("iif->if", Lam)
    ET = Lam / (1.0 + dl)[None, :, :]
    ET[[0, 1], [0, 1]] = 0.0
    pos = np.searchsorted(ex.frf.freq, chk.freq)
    rho_ET = np.abs(np.linalg.eigvals(np.moveaxis(ET, -1, 0))).max(axis=1)[pos]
    np.testing.assert_allclose(chk.rho_ET, rho_ET, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(chk.margin, 1.0 - rho_ET, rtol=1e-12, atol=1e-15)
    E = G / np.einsum("iif->if", G)[None, :, :]
    E[[0, 1], [0, 1]] = 0.0
    t = dl / (1.0 + dl)
    np.testing.assert_allclose(chk.t_max, np.abs(t).max(axis=0)[pos], rtol=1e-12)
    rho_absE = np.sqrt(np.abs(E[0, 1] * E[1, 0]))[pos]
    rho_abs = np.sqrt(np.abs(E[0, 1] * t[1] * E[1, 0] * t[0]))[pos]
    np.testing.assert_allclose(chk.rho_abs, rho_abs, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(chk.mu_E, rho_absE, rtol=1e-10)   # mu is exact for 2x2
    assert chk.verdict in ("certified", "stable but not certified", "unstable", "undetermined")


def test_method_named_constants():
    """The thresholds and defaults that docs/method.md states, by name or by value."""
    from frfdecouple.analysis import _loops_design as design
    from frfdecouple.analysis import _sets
    from frfdecouple.control import _nyquist
    from frfdecouple.decoupling import _candidates, _suggest, _units

    assert _units.UNIT_SPREAD_MAX == 2.0**8 and _units.UNIT_PROBE == 64         # section 3
    assert _candidates.SEARCH_REFINE_TOL == 1e-6                                    # section 7
    for name in ("WEIGHTED_GN_SWEEPS", "WEIGHTED_ALS_MAX_BYTES", "WEIGHTED_SUBSET_MIN_FREQ",
                 "RESTART_MAX_FLOPS", "RESTART_MIN_ITER"):
        assert hasattr(_candidates, name), name
    assert design.INTEGRATOR_FRACTION == 0.2 and design.COHERENCE_MIN == 0.8       # section 8
    assert design.DC_ZERO_SLOPE == 0.5 and design.CROSSOVER_TOL == 0.05
    assert design.ROLLOFF_CHOICES == (5.0, 3.0, 2.0)
    assert _nyquist.MAX_PHASE_STEP_DEG == 45.0 and _nyquist.HIGH_LOOP_MAX == 0.5
    assert _nyquist.LOW_LOOP_MAX == 0.9 and _nyquist.LOW_SLOPE_TOL == 0.15
    assert _nyquist.LOW_ANGLE_TOL_DEG == 15.0
    assert _suggest.BLOCK_GAIN == 10.0                                              # section 9
    assert inspect.signature(fd.suggest_blocks).parameters["max_block"].default == 3
    assert _sets.DOMINANCE_RATIO == 10.0                                            # section 10
    assert inspect.signature(fd.design_loops).parameters["max_lead"].default == 60.0
    assert inspect.signature(fd.design_loops).parameters["phase_margin"].default == 45.0
    assert inspect.signature(fd.cpd).parameters["tol"].default == 1e-12            # section 5
    from frfdecouple.control import certificate_radius, design_channels, loops_score  # noqa: F401


# -- docs/formats.md ---------------------------------------------------------------------------

def test_formats_csv_example_and_variants(tmp_path):
    """The CSV layout as formats.md writes it: its example, a preamble, a bare SISO export, a
    decimal comma with ``;``, and a phase without its unit refused."""
    example = re.search(r"^```\n(# frfdecouple FRF.*?)^```", FORMATS.read_text(encoding="utf-8"),
                        re.S | re.M).group(1)
    header, first = example.splitlines()[1:3]
    cells = first.split(",")[:5]
    (tmp_path / "a.csv").write_text(f"{header.removesuffix(',...')}\n{','.join(cells)}\n"
                                    f"1.0,2.0,0.5,0.5,-0.5\n")
    a = fd.load(tmp_path / "a.csv")
    assert a.H.shape == (1, 2, 2) and a.inputs == ("u1", "u2") and a.outputs == ("y1",)
    assert a.H[0, 1, 0] == 0.25 - 0.5j
    (tmp_path / "b.csv").write_text("Analyzer XYZ\nDate: today\n"
                                    "Frequency [Hz],Magnitude [dB],Phase [deg]\n1,0,0\n2,20,90\n")
    np.testing.assert_allclose(fd.load(tmp_path / "b.csv").H[0, 0], [1.0, 10j], atol=1e-14)
    (tmp_path / "c.csv").write_text("freq [Hz];Re H[y1,u1];Im H[y1,u1]\n1,5;1,0;0,5\n")
    assert fd.load(tmp_path / "c.csv", decimal=",").H[0, 0, 0] == 1.0 + 0.5j
    with pytest.raises(ValueError, match=r"decimal=','"):
        fd.load(tmp_path / "c.csv")
    (tmp_path / "d.csv").write_text('freq_hz,"Mag H[y1,u1]","Phase H[y1,u1]"\n1,1,0\n2,2,1\n')
    with pytest.raises(ValueError, match="must give its unit"):
        fd.load(tmp_path / "d.csv")


def test_formats_npz_layouts_and_coherence(tmp_path):
    """NPZ: ``freq_out_in`` detected, ``coherence`` transposed in that layout, names kept; an
    explicit wrong layout names the one to pass; a SISO vector; no pickles."""
    f = np.linspace(1.0, 10.0, 5)
    H = (np.arange(30) + 1j).reshape(2, 3, 5)
    np.savez(tmp_path / "a.npz", freq=f, H=np.moveaxis(H, -1, 0),
             coherence=np.full((5, 2), 0.9), inputs=np.array(["a", "b", "c"]),
             outputs=np.array(["x", "y"]))
    a = fd.load(tmp_path / "a.npz")
    assert np.array_equal(a.H, H) and a.coherence.shape == (2, 5) and a.inputs == ("a", "b", "c")
    np.savez(tmp_path / "b.npz", freq=f, H=H)
    with pytest.raises(ValueError, match="pass layout='out_in_freq'"):
        fd.load(tmp_path / "b.npz", layout="freq_out_in")
    np.savez(tmp_path / "c.npz", freq=f, H=np.arange(5.0) + 1j)
    assert fd.load(tmp_path / "c.npz").H.shape == (1, 1, 5)
    np.savez(tmp_path / "d.npz", freq=f, H=np.array([object()] * 5, dtype=object))
    with pytest.raises(ValueError, match="never unpickles"):
        fd.load(tmp_path / "d.npz")


def test_formats_mat_struct_omega_and_trailing_singletons(tmp_path):
    """MATLAB: struct fields ``struct.field``, ``w`` never taken silently, ``omega=`` in rad/s,
    and the dropped trailing singleton of a frequency-first one-input response restored with
    ``layout="freq_out_in"`` (the default ``"auto"`` refuses the 2-D array)."""
    import scipy.io

    f = np.linspace(1.0, 10.0, 5)
    H = (np.arange(30) + 1j).reshape(2, 3, 5)
    scipy.io.savemat(tmp_path / "a.mat", {"meas": {"H": H, "f": f}})
    assert np.array_equal(fd.load(tmp_path / "a.mat", H="meas.H", freq="meas.f").H, H)
    scipy.io.savemat(tmp_path / "b.mat", {"resp": H, "w": 2 * np.pi * f})
    with pytest.raises(ValueError, match="pass omega='w'"):
        fd.load(tmp_path / "b.mat")
    np.testing.assert_allclose(fd.load(tmp_path / "b.mat", omega="w").freq, f, rtol=1e-15)
    one_input = np.moveaxis(H[:, :1, :], -1, 0)[:, :, 0]          # (n_freq, n_out)
    scipy.io.savemat(tmp_path / "c.mat", {"frf": one_input, "Hz": f})
    c = fd.load(tmp_path / "c.mat", layout="freq_out_in")
    assert c.H.shape == (2, 1, 5) and np.array_equal(c.H, H[:, :1, :])
    with pytest.raises(ValueError, match="2-D"):
        fd.load(tmp_path / "c.mat")


def test_formats_round_trip_precision(tmp_path):
    """The table's round-trip column: exact NPZ, MAT (v5 and v7.3), CSV reim, binary UFF;
    magphase within 1e-15 relative; ASCII UFF 12 digits of H and 6 of the frequency."""
    rng = np.random.default_rng(3)
    f = np.linspace(0.5, 100.0, 30)
    H = rng.standard_normal((2, 3, 30)) + 1j * rng.standard_normal((2, 3, 30))
    frf = fd.FRF(f, H, inputs=("a", "b", "c"), outputs=("x", "y"))
    for name, opts in (("e.npz", {}), ("e.mat", {}), ("e73.mat", {"version": "7.3"}),
                       ("e.csv", {}), ("eb.uff", {"binary": True})):
        if name.endswith(".uff"):
            pytest.importorskip("pyuff")
        if name == "e73.mat":
            pytest.importorskip("h5py")
        fd.save(frf, tmp_path / name, **opts)
        assert fd.load(tmp_path / name) == frf, name
    fd.save(frf, tmp_path / "m.csv", form="magphase")
    assert np.max(np.abs(fd.load(tmp_path / "m.csv").H - H) / np.abs(H)) <= 1e-15
    fd.save(frf, tmp_path / "a.uff")
    u = fd.load(tmp_path / "a.uff")
    assert np.max(np.abs(u.H - H) / np.abs(H)) <= 5e-11
    assert np.max(np.abs(u.freq - f) / f) <= 5e-6
    assert u.inputs == frf.inputs and u.outputs == frf.outputs


def test_formats_result_files(tmp_path):
    """The result formats' keys as formats.md lists them, and what load_decoupling returns."""
    ex = fd.examples.paper_example(n_freq=200)
    d = fd.decouple(ex.frf, band=(1.0, 60.0))
    d.save(tmp_path / "r.json")
    d.save(tmp_path / "r.npz")
    meta = json.loads((tmp_path / "r.json").read_text())
    assert list(meta) == ["format", "version", "method", "rank", "Ty", "Tu", "rel_error", "band",
                          "options", "diagnostics", "frf"]
    assert meta["format"] == "frfdecouple-result/1" and meta["options"]["solver"] == "gn"
    with np.load(tmp_path / "r.npz") as z:
        assert {"siso", "freq", "decoupled", "meta"} <= set(z.files)
    rec = fd.load_decoupling(tmp_path / "r.npz")
    for name in ("Ty", "Tu", "rank", "rel_error", "method", "options", "diagnostics", "band",
                 "version", "frf_info", "path", "siso", "freq", "decoupled"):
        assert hasattr(rec, name), name
    assert np.array_equal(rec.Ty, d.Ty) and np.array_equal(rec.Tu, d.Tu)
    assert isinstance(rec.apply(ex.frf), fd.Decoupling)
    sets = fd.decouple_sets([ex.frf, fd.examples.paper_example(n_freq=150).frf])
    sets.save(tmp_path / "s.json")
    smeta = json.loads((tmp_path / "s.json").read_text())
    assert smeta["format"] == "frfdecouple-sets/1"
    assert {"format", "version", "Ty", "Tu", "rank", "method", "rel_error", "band",
            "normalise_sets", "options", "labels", "median", "p90", "worst_set", "set_norms",
            "warnings", "notes", "frf"} == set(smeta)
    srec = fd.load_decoupling(tmp_path / "s.json")
    assert np.array_equal(srec.Ty, sets.Ty)
    assert srec.diagnostics == {"warnings": smeta["warnings"], "notes": smeta["notes"]}


# -- the docstrings the API pages are built from -------------------------------------------

def _public_functions():
    """Public functions, and the public methods of the public classes."""
    for module, names in ((fd, fd.__all__), (fd.examples, fd.examples.__all__)):
        for name in names:
            obj = getattr(module, name, None)
            if inspect.isfunction(obj):
                yield f"{module.__name__}.{name}", obj
            elif inspect.isclass(obj):
                for attr, member in vars(obj).items():
                    if isinstance(member, (classmethod, staticmethod)):
                        member = member.__func__
                    if inspect.isfunction(member) and not attr.startswith("_") and member.__doc__:
                        yield f"{module.__name__}.{name}.{attr}", member


PUBLIC_FUNCTIONS = list(_public_functions())


@pytest.mark.parametrize("qualname, func", PUBLIC_FUNCTIONS, ids=[q for q, _ in PUBLIC_FUNCTIONS])
def test_parameters_section_holds_only_parameters(qualname, func):
    """numpydoc reads every unindented line of a Parameters section as a parameter: a paragraph
    left there (it was in ``save`` and ``avis_like``) shows on the API page as a parameter
    named by its first words."""
    from numpydoc.docscrape import FunctionDoc

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        doc = FunctionDoc(func)
    names = {n.strip().lstrip("*") for p in doc["Parameters"] for n in p.name.split(",")}
    params = set(inspect.signature(func).parameters) - {"self", "cls"}
    assert names <= params | {"kwargs", "options"}, sorted(names - params)


#: Public functions whose first argument is a plant (FRF or python-control FRD) and which have
#: a Raises section: a non-FRF argument raises TypeError, which the section must list.
FRF_FIRST = ("rga", "rga_number", "gershgorin_ratio", "interaction_bound", "offdiagonal_energy",
             "interaction_summary", "plot_bode_matrix", "plot_interaction", "decouple",
             "decouple_blocks", "suggest_blocks", "static_decouple", "compare")


@pytest.mark.parametrize("name", FRF_FIRST)
def test_raises_section_lists_the_type_error(name):
    from numpydoc.docscrape import FunctionDoc

    func = getattr(fd, name)
    raises = {r.type for r in FunctionDoc(func)["Raises"]}
    assert "TypeError" in raises, f"{name}: Raises section {sorted(raises)}"
    with pytest.raises(TypeError, match="must be an FRF"):
        func("not a plant", *([[1, 1]] if name == "decouple_blocks" else []))


def test_io_raises_sections_match_what_is_raised(tmp_path):
    """``load``, ``save``, ``export_transforms`` and ``load_transforms`` raise what their Raises
    sections list."""
    from numpydoc.docscrape import FunctionDoc

    def listed(func):
        return {r.type for r in FunctionDoc(func)["Raises"]}

    frf = fd.FRF(np.linspace(1.0, 10.0, 4), np.ones((2, 2, 4), complex))
    fd.save(frf, tmp_path / "x.npz")
    (tmp_path / "d.npz").mkdir()
    cases = [
        (fd.load, TypeError, lambda: fd.load(123)),
        (fd.load, TypeError, lambda: fd.load(tmp_path / "x.npz", bogus=1)),
        (fd.load, ValueError, lambda: fd.load(tmp_path / "x.xls")),
        (fd.load, IsADirectoryError, lambda: fd.load(tmp_path / "d.npz")),
        (fd.load, FileNotFoundError, lambda: fd.load(tmp_path / "none.npz")),
        (fd.save, TypeError, lambda: fd.save(np.ones(3), tmp_path / "y.npz")),
        (fd.save, TypeError, lambda: fd.save(frf, tmp_path / "y.npz", bogus=1)),
        (fd.save, ValueError, lambda: fd.save(frf, tmp_path / "y.mat", version="4")),
        (fd.save, FileExistsError, lambda: fd.save(frf, tmp_path / "x.npz", force=False)),
        (fd.save, FileNotFoundError, lambda: fd.save(frf, tmp_path / "no" / "y.npz")),
        (fd.export_transforms, TypeError, lambda: fd.export_transforms("x", tmp_path / "t")),
        (fd.load_transforms, FileNotFoundError, lambda: fd.load_transforms(tmp_path / "none")),
    ]
    dec = fd.apply(frf, np.eye(2), np.eye(2))
    fd.export_transforms(dec, tmp_path / "t")
    cases.append((fd.export_transforms, FileExistsError,
                  lambda: fd.export_transforms(dec, tmp_path / "t")))
    (tmp_path / "bad_Ty.csv").write_text("garbage\n")
    (tmp_path / "bad_Tu.csv").write_text("garbage\n")
    cases.append((fd.load_transforms, ValueError, lambda: fd.load_transforms(tmp_path / "bad")))
    for func, exc, call in cases:
        assert exc.__name__ in listed(func), (func.__name__, exc.__name__)
        with pytest.raises(exc):
            call()


def test_method_one_block_over_a_diagonal_plant_sorts_by_energy():
    """Section 9: one block over a square plant gives orthogonal ``Ty``, ``Tu``; over an already
    diagonal plant the identity up to the channels' order, sorted by decreasing energy."""
    ex = fd.examples.paper_example(n_freq=200)
    H = np.zeros((3, 3, 200), complex)
    H[0, 0], H[1, 1], H[2, 2] = ex.siso[0], 3 * ex.siso[1], 0.2 / (1 + 1j * ex.frf.freq / 3)
    b = fd.decouple_blocks(fd.FRF(ex.frf.freq, H), (3,))
    np.testing.assert_allclose(b.Ty.T @ b.Ty, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(b.Tu @ b.Tu.T, np.eye(3), atol=1e-12)
    order = np.argsort([-np.linalg.norm(H[i, i]) for i in range(3)])
    assert list(order) != [0, 1, 2]
    np.testing.assert_allclose(b.Ty, np.eye(3)[:, order], atol=1e-10)
    np.testing.assert_allclose(b.Tu, np.eye(3)[order, :], atol=1e-10)
    # the diagonal tensor decoupling keeps the plant's own order: Ty = Tu = I
    d = fd.decouple(fd.FRF(ex.frf.freq, H))
    np.testing.assert_allclose(d.Ty, np.eye(3), atol=1e-10)
    np.testing.assert_allclose(d.Tu, np.eye(3), atol=1e-10)


def test_method_block_measure_invariances():
    """Section 9's table: ``rho(N)`` is invariant to any invertible input-side block transform
    and to ``blockdiag(c_k Q_k)`` on the output side; the off-block energy is invariant to
    block orthogonal transforms on both sides but not to a general input-side one."""
    rng = np.random.default_rng(5)
    frf = _plant(3, 3, seed=4)
    blocks = (2, 1)
    rho, off = fd.block_interaction_bound(frf, blocks), fd.offblock_energy(frf, blocks)

    def blockdiag(a, b):
        out = np.zeros((3, 3))
        out[:2, :2], out[2:, 2:] = a, b
        return out

    def q(n):
        return np.linalg.qr(rng.standard_normal((n, n)))[0]

    def moved(left, right):
        return fd.FRF(frf.freq, np.einsum("ij,jkf,kl->ilf", left, frf.H, right, optimize=True))

    general_in = blockdiag(rng.standard_normal((2, 2)) + 2 * np.eye(2), [[3.0]])
    np.testing.assert_allclose(fd.block_interaction_bound(moved(np.eye(3), general_in), blocks),
                               rho, rtol=1e-10)
    assert np.abs(fd.offblock_energy(moved(np.eye(3), general_in), blocks) - off).max() > 1e-3
    scaled_q = blockdiag(2.0 * q(2), [[-7.0]])
    np.testing.assert_allclose(fd.block_interaction_bound(moved(scaled_q, np.eye(3)), blocks),
                               rho, rtol=1e-10)
    both = moved(blockdiag(q(2), [[1.0]]), blockdiag(q(2), [[-1.0]]))
    np.testing.assert_allclose(fd.offblock_energy(both, blocks), off, rtol=1e-10)
    np.testing.assert_allclose(fd.block_interaction_bound(both, blocks), rho, rtol=1e-10)


def test_band_statistics_are_numpys_percentiles():
    """``median`` / ``p90`` of every summary (README, method section 6) are the 50th and 90th
    percentiles over the band's frequencies, edges inclusive, as ``numpy.percentile``
    computes them."""
    frf = _plant(3, 3, seed=6, n_freq=57)
    band = (frf.freq[4], frf.freq[40])        # grid points: the edges are inside
    s = fd.interaction_summary(frf, band)
    rho = fd.interaction_bound(frf)[4:41]
    assert s.n_freq == 37
    stats = s.stats["interaction_bound"]
    assert stats.median == pytest.approx(np.percentile(rho, 50), rel=1e-12)
    assert stats.p90 == pytest.approx(np.percentile(rho, 90), rel=1e-12)
    assert stats.max == pytest.approx(rho.max(), rel=1e-12)


@pytest.mark.parametrize("kind, sample_time", [("lead_lag", None), ("pid", 5e-4)])
def test_method_loop_design_formulas(kind, sample_time):
    """Section 8, loop design: ``k(s)`` is the product of its documented factors (and for
    ``kind="pid"`` the parallel PID times the roll-off), ``|g_ii k_i| = 1`` at the crossover,
    the phase margin is ``180 + arg L`` unwrapped, a digital loop carries
    ``sinc(f Ts) exp(-j 3 pi f Ts)`` and Tustin prewarped at ``fc`` matches ``k`` there."""
    ex = fd.examples.paper_example(n_freq=800)
    d = fd.decouple(ex.frf, band=(1.0, 60.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fd.DecouplingWarning)
        design = fd.design_loops(d, bandwidth=20.0, kind=kind, sample_time=sample_time)
    f = ex.frf.freq
    s = 2j * np.pi * f

    def w(hz):
        return 2 * np.pi * hz

    for c in design.controllers:
        assert c.feasible
        k = c.gain * np.ones_like(s)
        if c.integrator_freq is not None:
            k = k * (1 + 2 * np.pi * c.integrator_freq / s)
        if c.lag_freq is not None:
            k = k / (1 + s / (2 * np.pi * c.lag_freq))
        if c.lead_zero_freq is not None:
            k = k * (1 + s / w(c.lead_zero_freq)) / (1 + s / w(c.lead_pole_freq))
        if c.rolloff_freq is not None:
            k = k / (1 + s / (2 * np.pi * c.rolloff_freq))
        np.testing.assert_allclose(np.polyval(c.num, s) / np.polyval(c.den, s), k, rtol=1e-12)
        if kind == "pid":
            pid = (c.kp + c.ki / s + c.kd * s / (1 + s * c.tf)) / (1 + s / w(c.rolloff_freq))
            np.testing.assert_allclose(pid, k, rtol=1e-12)
        if sample_time is not None:
            zc, sc = np.exp(2j * np.pi * c.bandwidth * sample_time), 2j * np.pi * c.bandwidth
            kz = np.polyval(c.num_z, zc) / np.polyval(c.den_z, zc)
            assert kz == pytest.approx(np.polyval(c.num, sc) / np.polyval(c.den, sc), rel=1e-10)
    if sample_time is not None:
        np.testing.assert_allclose(design.loop_delay, np.sinc(f * sample_time)
                                   * np.exp(-3j * np.pi * f * sample_time), rtol=1e-13)
    L = design.loop()
    for i, fc in enumerate(design.crossover):
        assert fc == pytest.approx(20.0, rel=0.05)                   # within 5 % of the target
        mag = np.exp(np.interp(np.log(fc), np.log(f), np.log(np.abs(L[i]))))
        assert mag == pytest.approx(1.0, rel=1e-9)
        phase = np.interp(np.log(fc), np.log(f), np.degrees(np.unwrap(np.angle(L[i]))))
        assert design.phase_margin[i] == pytest.approx(180.0 + phase, abs=1e-9)


def test_method_avis_like_modes():
    """Section 4 and ``avis_like``'s docstring: suspension modes between 1 and 4 Hz (the
    docstring's 1 to 5), flexible modes drawn in 85-380 Hz, 600 kg and about 48, 80, 113 kg m^2."""
    for seed in (0, 1, 2):
        p = fd.examples.avis_like(seed=seed, n_freq=20).params
        assert np.all((p.rigid_freq > 1.0) & (p.rigid_freq < 4.0)), p.rigid_freq
        assert np.all((p.flex_freq >= 85.0) & (p.flex_freq <= 380.0)), p.flex_freq
        assert p.mass == 600.0
        np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(p.inertia)), [48, 80, 113], rtol=0.02)


def test_integrator_and_a_0_hz_bin(cli, tmp_path):
    """``--integrator P`` (method section 3): with ``P > 0`` a 0 Hz bin gets no weight (the fit
    is that of the plant without it), with ``P < 0`` it is refused."""
    ex = fd.examples.paper_example(n_freq=200)
    f = np.concatenate([[0.0], ex.frf.freq])
    H = np.concatenate([ex.frf.H[:, :, :1].real + 0j, ex.frf.H], axis=2)
    with0 = fd.decouple(fd.FRF(f, H), integrator=1)
    without = fd.decouple(ex.frf, integrator=1)
    np.testing.assert_allclose(with0.Ty, without.Ty, atol=1e-9)
    np.testing.assert_allclose(with0.Tu, without.Tu, atol=1e-9)
    help_text = " ".join(_subparsers()["decouple"].format_help().split())
    assert "with P > 0 a 0 Hz bin gets no weight, with P < 0 it is refused" in help_text
    fd.save(fd.FRF(f, H), tmp_path / "dc.npz")
    r = cli("decouple", "dc.npz", "--method", "tensor", "--integrator", -1, cwd=tmp_path)
    assert r.returncode == 2 and "0 Hz" in r.stderr


#: Paths the pages name as examples of files to create, not files that exist.
PLACEHOLDERS = {"src/frfdecouple/io/_x.py"}


@pytest.mark.parametrize("page", ["README.md", "CONTRIBUTING.md"])
def test_relative_links_resolve(page):
    """Every relative link of the top-level pages names an existing file (anchors into
    ``docs/method.md`` are checked by ``tests/test_method_links.py``; ``docs/`` by Sphinx)."""
    text = (ROOT / page).read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    assert links
    for link in links:
        if "://" in link:
            continue
        assert (ROOT / link).exists(), f"{page} links to {link}, which does not exist"
    # the files the README names in backticks as documentation exist too
    for name in re.findall(r"`((?:docs|examples|src|benchmarks|tests)/[\w./-]+)`", text):
        if "*" in name or "_build" in name or name in PLACEHOLDERS:
            continue
        module, _, attr = name.rpartition(".")
        if not (ROOT / name).exists() and (ROOT / f"{module}.py").is_file():   # module.function
            assert f"def {attr}(" in (ROOT / f"{module}.py").read_text(encoding="utf-8"), name
            continue
        assert (ROOT / name).exists(), f"{page} names {name}, which does not exist"


def test_readme_other_snippets_run(tmp_path, monkeypatch):
    """The README's snippets after the Quick start run in order on the published example (its
    grid shortened; three grids of it as the sets) and give what their comments say."""
    blocks = _blocks(README, "python")
    first = blocks[0].replace("fd.examples.paper_example()",
                              "fd.examples.paper_example(n_freq=400)")
    assert first != blocks[0]
    sets = [fd.examples.paper_example(n_freq=n).frf for n in (200, 250, 300)]
    for k, frf in enumerate(sets):
        fd.save(frf, tmp_path / f"set{k}.npz")
    monkeypatch.chdir(tmp_path)
    env: dict = {"print": lambda *a: None, "frf_a": sets[0], "frf_b": sets[1],
                 "frf_c": sets[2], "paths": [f"set{k}.npz" for k in range(3)]}
    exec(compile(first, "README.md", "exec"), env)  # noqa: S102 - the README's own code
    for block in blocks[1:]:
        # in-process (max_workers=0): worker processes re-import the caller's main module
        block = block.replace('method="robust")', 'method="robust", max_workers=0)')
        exec(compile(block, "README.md", "exec"), env)  # noqa: S102
    d = env["d"]
    assert isinstance(d, fd.Decoupling) and d.method == "robust"
    assert any("chose" in n for n in d.diagnostics.notes)             # which candidate won
    assert "candidate" in env["search"].table()
    assert isinstance(env["s"], fd.BlockSuggestion)
    assert [b.H.shape[:2] for b in env["b"].block_frfs] == [(k, k) for k in env["s"].blocks]
    assert "worst set" in env["common"].summary()
    assert isinstance(env["best"], fd.SetDecoupling)
    run = env["run"]
    assert len(run) == 3 and all(r.ok for r in run)
    header = (tmp_path / "summary.csv").read_text().splitlines()[0]
    assert header.startswith("item,method,chosen,median_before,p90_before,median_after")


def test_method_sets_weights():
    """Section 10: each set's weight is ``1 / ||X_s||_F`` (``set_norms``, the stacked real
    tensor over the band); without ``normalise_sets`` a set above ``DOMINANCE_RATIO`` times the
    median of the others is warned about."""
    a = fd.examples.paper_example(n_freq=200).frf
    b = fd.examples.paper_example(n_freq=250).frf
    big = fd.FRF(b.freq, 100 * b.H)
    res = fd.decouple_sets([a, big])
    norms = [np.linalg.norm(np.concatenate([f.H.real, f.H.imag], axis=2)) for f in (a, big)]
    np.testing.assert_allclose(res.set_norms, norms, rtol=1e-12)
    with pytest.warns(fd.DecouplingWarning, match="dominates the common fit"):
        fd.decouple_sets([a, big], normalise_sets=False)


def test_method_zero_diagonal_and_overflow():
    """Section 6: a zero diagonal element makes ``rho(|E|)`` and the Gershgorin ratios ``inf``
    there (with a warning), the off-diagonal energy only a zero diagonal as a whole; a ratio
    that overflows float64 makes ``rho(|E|)`` ``inf``, counted above 1 in the statistics."""
    f = np.array([1.0, 2.0, 3.0])
    H = np.ones((2, 2, 3), complex) * np.array([[1.0, 0.5], [0.5, 1.0]])[:, :, None]
    H[1, 1, 1] = 0.0
    frf = fd.FRF(f, H)
    with pytest.warns(fd.DecouplingWarning):
        assert np.isinf(fd.interaction_bound(frf)).tolist() == [False, True, False]
    with pytest.warns(fd.DecouplingWarning):
        assert np.isinf(fd.gershgorin_ratio(frf)[1, 1])
    assert np.all(np.isfinite(fd.offdiagonal_energy(frf)))
    H[:, :, 1] = [[0.0, 0.5], [0.5, 0.0]]
    with pytest.warns(fd.DecouplingWarning):
        assert np.isinf(fd.offdiagonal_energy(fd.FRF(f, H))[1])
    big = np.ones((2, 2, 3), complex) * np.array([[1.0, 0.1], [0.1, 1.0]])[:, :, None]
    big[0, 1, 2], big[1, 1, 2] = 1e300, 1e-300
    with pytest.warns(fd.DecouplingWarning):
        s = fd.interaction_summary(fd.FRF(f, big))
    assert s.stats["interaction_bound"].max == np.inf
    assert s.dominant_fraction == pytest.approx(2 / 3)      # the overflowing bin counts above 1
