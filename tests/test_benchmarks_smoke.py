"""The benchmark script works: ``benchmarks/run.py --smoke`` writes every section.

This checks the script, not how fast anything is (no timed assertions).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RUN = ROOT / "benchmarks" / "run.py"

# each test runs the benchmark script in a subprocess
pytestmark = [pytest.mark.skipif(not RUN.exists(), reason="benchmarks/ not in this checkout"),
              pytest.mark.slow]


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(RUN), *args], cwd=cwd, text=True,
                          capture_output=True, timeout=300)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "BENCHMARKS.md"
    proc = _run("--smoke", "--output", str(out), cwd=out.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_every_section_is_written(smoke: Path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import report
    finally:
        sys.path.pop(0)
    text = smoke.read_text()
    for heading in report.SECTIONS:
        assert heading in text, heading
    for case in ("### paper", "### 8x8", "### swamp", "### 32x32", "### hard-modal",
                 "### hard-grid", "### hard-weak"):
        assert case in text
    # every solver appears in the tables, installed or not
    for label in ("frfdecouple cpd (gn)", "frfdecouple cpd (als)", "TensorLy parafac",
                  "TensorLy parafac + line search", "pyttb cp_als", "pytensorlab cpd"):
        assert f"| {label} |" in text, label
    assert "**Smoke run**" in text


def test_figures_and_raw_results(smoke: Path):
    figs = smoke.parent / "benchmarks" / "figures"
    text = smoke.read_text()
    for name in ("time_vs_n.png", "time_vs_nfreq.png"):
        png = figs / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"](benchmarks/figures/{name})" in text
    raw = json.loads((smoke.parent / "benchmarks" / "results.json").read_text())
    assert raw["smoke"] is True
    ours = [m for m in raw["measurements"] if m["solver"] == "ours-gn"]
    assert len(ours) == len(raw["cases"]) == 11
    # the harder plants run ours only
    hard = {c["name"] for c in raw["cases"] if c["group"] == "hard"}
    assert hard == {"hard-modal", "hard-grid", "hard-weak"}
    assert all(m["solver"] == "ours-gn" for m in raw["measurements"] if m["case"] in hard)
    # our solver ran on every case and recovered the planted factors of the easy ones
    for m in ours:
        assert m["unavailable"] is None
        assert len(m["runs"]) == 1 and m["runs"][0]["status"] != "error", m
    # the user path ran every step of its smoke cases, each with a time and no error
    user = raw["user_path"]
    steps = {(t["case"], t["step"]) for t in user["timings"]}
    assert {("paper", "decouple+summary"), ("paper", "robust"), ("paper", "peer"),
            ("8x8", "robust"), ("cli", "cli"), ("estimate", "estimate_frf")} <= steps
    for t in user["timings"]:
        assert t["seconds"] is not None and t["error"] == "", t
    assert "### User-path targets" in text and "| 8x8: robust_decouple <= 20x cpd |" in text
    paper = next(m for m in ours if m["case"] == "paper")["runs"][0]
    assert paper["congruence"] > 1 - 1e-9 and paper["rel_error"] < 1e-10


def test_bad_options_are_refused(tmp_path: Path):
    proc = _run("--smoke", "--cases", "nope", "--output", str(tmp_path / "b.md"), cwd=tmp_path)
    assert proc.returncode != 0 and "unknown case(s) ['nope']" in proc.stderr
    proc = _run("--repeats", "0", "--output", str(tmp_path / "b.md"), cwd=tmp_path)
    assert proc.returncode == 2 and "--repeats must be >= 1" in proc.stderr
    assert not (tmp_path / "b.md").exists()


def test_case_and_solver_selection(tmp_path: Path):
    out = tmp_path / "sub.md"
    proc = _run("--smoke", "--cases", "paper", "--solvers", "ours-gn,pytensorlab",
                "--output", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = out.read_text()
    assert "### paper" in text and "### swamp" not in text
    assert "| TensorLy parafac |" not in text
    # a peer that is not importable is reported, not silently skipped
    if "pytensorlab | not installed" in text:
        assert "| pytensorlab cpd | 0 | - | not installed" in text
