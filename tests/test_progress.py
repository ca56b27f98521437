"""Progress a log can read: plain lines with the share, rate and ETA when stderr is not a
terminal (clock injected: no timing in the test)."""

from __future__ import annotations

import io

from sentinel_slam.progress import LogProgress, NoProgress, format_eta, progress


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_log_lines_every_few_seconds_with_eta():
    clock, out = _Clock(), io.StringIO()
    p = LogProgress(100, "runs", "run", prefix="sentinel experiment", every_s=5.0,
                    stream=out, clock=clock, first_after_s=2.0)
    clock.t += 1.0
    p.update(10)                       # before the first delay: silent (quick runs print none)
    assert out.getvalue() == ""
    clock.t += 1.5
    p.update(15)                       # 25 runs in 2.5 s: 10 run/s, 75 left: 7.5 s
    assert out.getvalue() == "sentinel experiment: runs 25/100 (25%), 10.0 run/s, ETA 0:08\n"
    clock.t += 1.0
    p.update(5)                        # within 5 s of the last line: silent
    assert out.getvalue().count("\n") == 1
    clock.t += 5.0
    p.update(20)
    assert out.getvalue().splitlines()[-1].startswith("sentinel experiment: runs 50/100 (50%)")
    p.close()
    assert out.getvalue().splitlines()[-1] == "sentinel experiment: runs 50/100 done in 0:08"


def test_a_quick_run_prints_nothing():
    clock, out = _Clock(), io.StringIO()
    with LogProgress(3, "bags", "bag", stream=out, clock=clock, first_after_s=2.0) as p:
        p.update(3)
    assert out.getvalue() == ""


def test_not_a_terminal_gives_log_lines_and_off_gives_nothing(monkeypatch):
    monkeypatch.setattr("sys.stderr", io.StringIO())   # no isatty() -> True
    assert isinstance(progress(10, "x", enabled=None), LogProgress)
    assert isinstance(progress(10, "x", enabled=False), NoProgress)


def test_format_eta():
    assert format_eta(95) == "1:35"
    assert format_eta(7390) == "2:03:10"
    assert format_eta(float("inf")) == "?"
