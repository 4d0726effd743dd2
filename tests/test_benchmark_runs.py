"""The user-path benchmark's run rule (``benchmarks/userpath.py``): how many timed runs a step gets.

A clock advanced by the step itself stands in for ``time.perf_counter``, so the counts are
exact whatever the machine's speed (no timing is measured or asserted).
"""

from __future__ import annotations

import json
import os
import sys
import types
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"

pytestmark = pytest.mark.skipif(not (BENCH / "userpath.py").exists(),
                                reason="benchmarks/ not in this checkout")


class _Pipe:
    def __init__(self) -> None:
        self.sent: list[Any] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg)

    def close(self) -> None:
        pass


@pytest.fixture()
def userpath(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(BENCH))
    import userpath as mod

    yield mod
    sys.modules.pop("userpath", None)


@pytest.mark.parametrize(("seconds", "runs"), [
    (1.0, 7),    # cheap: every repeat fits in the budget
    (4.0, 3),    # 4 + 4 + 4 s: the budget is spent after the third run
    (6.0, 3),    # the budget is spent after two runs, but three are the minimum
    (9.99, 3),
    (10.0, 1),   # one run takes the whole budget: no second one
    (25.0, 1),
])
def test_runs_of_a_step(userpath: Any, monkeypatch: pytest.MonkeyPatch, seconds: float,
                        runs: int) -> None:
    clock = [0.0]
    monkeypatch.setattr(userpath.time, "perf_counter", lambda: clock[0])

    def step() -> dict[str, Any]:
        clock[0] += seconds
        return {}

    pipe = _Pipe()
    userpath._child(pipe, step, userpath.REPEATS, userpath.BUDGET)
    assert pipe.sent[-1] is None
    times = [m[0] for m in pipe.sent[:-1]]
    assert times == pytest.approx([seconds] * runs)
    assert userpath.MIN_RUNS == 3 and userpath.BUDGET == 10.0 and userpath.REPEATS == 7


def test_a_failing_step_is_reported(userpath: Any) -> None:
    def step() -> dict[str, Any]:
        raise RuntimeError("boom")

    pipe = _Pipe()
    userpath._child(pipe, step, 7, 10.0)
    assert pipe.sent[-1] is None
    assert pipe.sent[0][0] is None and "boom" in pipe.sent[0][3]


def test_a_cli_step_has_no_peak_memory_whatever_the_cases(userpath: Any) -> None:
    """The CLI's work runs in a child process of the worker: its peak is not recorded, also
    when only some cases run (the early return without ``estimate_frf``)."""
    timings = [userpath.Timing("cli", "cpd", 0.02, peak_mb=9.0),
               userpath.Timing("cli", "cli", 1.4, peak_mb=0.3)]
    got = userpath._user_result(timings, {"cli": 1e-3}, {"cli": "a plant"}, False)
    assert [t["peak_mb"] for t in got["timings"]] == [9.0, None]
    assert got["one_pass"] == {"cli": 1e-3} and got["smoke"] is False


def test_the_cli_step_runs_with_bytecode_caching(userpath: Any, monkeypatch: pytest.MonkeyPatch,
                                                 tmp_path: Path) -> None:
    """The timed CLI process is started without PYTHONDONTWRITEBYTECODE (as a user's
    installation runs it after its first start), whatever the benchmark's environment."""
    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    seen: list[dict[str, str]] = []

    def fake_run(cmd: list[str], **kw: Any) -> Any:
        seen.append(kw["env"])
        Path(cmd[cmd.index("--json") + 1]).write_text(json.dumps({"options": {"chosen": "x"}}))
        return types.SimpleNamespace(returncode=0, stderr="")

    monkeypatch.setattr(userpath.subprocess, "run", fake_run)
    from frfdecouple.examples import planted_system

    run = userpath.step_fn("cli", planted_system(2, 2, 20, noise=1e-3, seed=0).frf, tmp_path)
    assert run() == {"chosen": "x"}
    assert "PYTHONDONTWRITEBYTECODE" not in seen[0]
    assert seen[0].get("PATH") == os.environ.get("PATH")  # the rest of the environment stands
