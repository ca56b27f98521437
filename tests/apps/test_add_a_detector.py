"""Adding a detector is one file and one registration line: the walk-through of docs/engine.md,
done. The test writes the page's example file into a package of its own, registers it with one
line, and finds the detector in the parameter dump, the generated reference, the per-scan CSV of
`sentinel score` (in process), the output bag's /diagnostics and /sentinel/beams, and the live
node's outputs; afterwards the registry is as before."""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from sentinel_slam.apps.live import NodeCore
from sentinel_slam.core.detectors import REGISTRY, detector_names, registered
from sentinel_slam.params import get_profile
from sentinel_slam.reference import csv_markdown, parameters_markdown
from sentinel_slam.ros import messages as m
from sentinel_slam.ros.bag import BagReader
from sentinel_slam.ros.beams import BEAMS_TOPIC

from .conftest import RANGE_MIN, T0_NS, make_bag, make_scan, room_ranges

ENGINE_PAGE = Path(__file__).resolve().parents[2] / "docs" / "engine.md"
PACKAGE = "sentinel_test_plugin"
SPEC = f"{PACKAGE}.near:Near"
NEAR_M = 0.3  # the example's default near_m


def _example_source() -> str:
    """The python block right after the page's marker comment."""
    text = ENGINE_PAGE.read_text(encoding="utf-8")
    found = re.search(r"<!-- the example detector[^>]*-->\s*```python\n(.*?)^```", text,
                      re.S | re.M)
    assert found, "docs/engine.md lost its example detector"
    return found.group(1)


@pytest.fixture
def plugin_package(tmp_path, monkeypatch):
    """The page's example as `sentinel_test_plugin/near.py` on sys.path (removed after)."""
    pkg = tmp_path / PACKAGE
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "near.py").write_text(_example_source())
    monkeypatch.syspath_prepend(str(tmp_path))
    yield SPEC
    for name in [n for n in sys.modules if n == PACKAGE or n.startswith(PACKAGE + ".")]:
        del sys.modules[name]


def _near_ranges(i: int) -> np.ndarray:
    """The room, with `i % 4` beams a cable's 0.2 m away and one return below range_min
    (invalid: never flagged)."""
    r = room_ranges()
    r[100:100 + i % 4] = 0.2
    r[200] = RANGE_MIN / 2
    return r


def _near_loop(ranges: np.ndarray) -> np.ndarray:
    """Plain-loop reference of the example's flags (valid returns nearer than 0.3 m)."""
    out = np.zeros(ranges.shape[0], dtype=bool)
    for i, b in enumerate(ranges):
        if np.isfinite(b) and RANGE_MIN < b < 12.0 and b < NEAR_M:
            out[i] = True
    return out


def test_the_walk_through_detector_reaches_every_output(plugin_package, tmp_path, cli):
    assert "near" not in REGISTRY
    with registered(plugin_package):  # the one registration line
        assert detector_names()[-1] == "near"

        # the parameter dump: its block, at its defaults, with unit, source and meaning
        code, dump, _ = cli("params", "--dump")
        assert code == 0
        assert re.search(r"\n      near:\n        enabled: false  # an example plugin; run "
                         r"the near-return detector\n", dump)
        assert ("        near_m: 0.3  # [m]; the robot's footprint radius; valid returns "
                "nearer than this are flagged\n") in dump
        assert re.search(r"#   near +off\n", dump)
        # the generated reference: the parameter table and the CSV columns
        assert "| `detection.near.near_m` | `0.3` | `0.3` | m | > 0 |" in parameters_markdown()
        assert ("| `n_near` | detector near | valid returns nearer than detection.near.near_m "
                "(flagged) |") in csv_markdown()
        # validated like every block: an unknown key and an out-of-range value are refused
        code, _, err = cli("params", "--dump", "-p", "detection.near.near:=1")
        assert code == 2
        assert "unknown parameter 'detection.near.near'; did you mean 'detection.near." \
               "near_m'?" in err
        code, _, err = cli("params", "--dump", "-p", "detection.near.near_m:=0")
        assert code == 2
        assert "'detection.near.near_m' must be > 0.0" in err

        # sentinel score: CSV columns and rows, /diagnostics and /sentinel/beams of the bag
        bag = make_bag(tmp_path / "in", n_scans=12, depth=False, scan_ranges=_near_ranges)
        out, table = tmp_path / "out", tmp_path / "run.csv"
        code, _, err = cli("score", bag.path, "--out", out, "--csv", table, "--profile",
                           "paper", "-p", "detection.near.enabled:=true", "--quiet")
        assert code == 0, err
        rows = list(csv.DictReader(table.open()))
        assert list(rows[0])[-2:] == ["near", "n_near"]
        scans = bag.scans
        assert len(rows) == len(scans)
        want = [_near_loop(s.ranges) for s in scans]
        assert [int(float(r["n_near"])) for r in rows] == [int(w.sum()) for w in want]
        assert [float(r["near"]) for r in rows] == pytest.approx(
            [1.0 - w.sum() / w.size for w in want], abs=1e-6)
        diags, beams = [], []
        with BagReader(out) as b:
            for raw in b.messages(b.connections_for(["/diagnostics", BEAMS_TOPIC])):
                msg = b.deserialize(raw)
                (diags if raw.connection.topic == "/diagnostics" else beams).append(msg)
        kv = [{k.key: k.value for k in d.status[0].values} for d in diags]
        assert [int(float(x["n_near"])) for x in kv] == [int(w.sum()) for w in want]
        assert len(beams) == len(scans)
        for msg, s, w in zip(beams, scans, want, strict=True):
            rel = np.asarray(msg.intensities)
            valid = np.isfinite(s.ranges) & (s.ranges > RANGE_MIN) & (s.ranges < 12.0)
            assert np.array_equal(rel == 0.0, ~valid | w)  # flagged beams masked, no other

        # the live node: /diagnostics and /sentinel/beams of each scan
        params = get_profile("paper").with_values({"detection.near.enabled": True})
        sent: list[tuple[str, bytes]] = []
        core = NodeCore(params, lambda key, payload: sent.append((key, bytes(payload))),
                        log=lambda line: None, mono_ns=lambda: 10**10, wall_ns=lambda: 10**18)
        for i in range(4):
            core.handle("scan", m.serialize(m.scan_to_msg(
                make_scan(T0_NS + i * 100_000_000, _near_ranges(i)))))
        live_kv = [{k.key: k.value for k in d.status[0].values}
                   for d in (m.deserialize(p, m.MSGTYPES["diagnostics"])
                             for k, p in sent if k == "diagnostics")
                   if d.status[0].name == "sentinel"]
        assert [int(float(x["n_near"])) for x in live_kv] == [0, 1, 2, 3]
        live_beams = [m.deserialize(p, m.MSGTYPES["scan"]) for k, p in sent if k == "beams"]
        assert [int(np.count_nonzero(np.asarray(b.intensities)[100:104] == 0.0))
                for b in live_beams] == [0, 1, 2, 3]

    # the registry, the profiles and the dump are as before
    assert "near" not in REGISTRY
    assert not hasattr(get_profile("deployment").detection, "near")
    code, dump, _ = cli("params", "--dump")
    assert "near:" not in dump
