"""The corpus: fixed inputs scored through `sentinel score`, `sentinel batch` and `sentinel map`,
to show that a restructuring moved nothing.

Two uses:

- a developer's check of a refactor, byte for byte on one machine::

      python -m tests.corpus snapshot DIR_BEFORE     # at the old commit
      python -m tests.corpus snapshot DIR_AFTER      # at the new one
      python -m tests.corpus compare DIR_BEFORE DIR_AFTER

  A snapshot holds every case's CSV and, per output file and per topic of every output bag, a
  SHA-256 of the messages (timestamp and raw CDR bytes, in order) in ``digests.json``. Digests
  are compared between two snapshots taken on the same machine, never against a recorded hash.

- the suite's regression check (``tests/corpus/test_corpus.py``): a few cases scored in the test and
  compared with the CSVs in ``tests/corpus/golden/`` column by column, the discrete columns
  (gate, reason, counts, validity) exactly and the scores within :data:`REL_TOL`, so a change of
  behaviour shows there while a different CPU's last bits do not. After an intended change of
  behaviour, rewrite them with ``python -m tests.corpus golden`` and say why in the commit.

The inputs are simulated runs (deterministic from their seeds) of the arena's conditions with and
without depth, the office world with its glass, mirror and foil, a LiDAR dropout, an sqlite3 bag,
and the real recordings in the shared data folder when it is there, with and without a map.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import shutil
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

try:  # under pytest the tests folder is on sys.path; as `python -m tests.corpus`, the repository
    from real_recordings import real_data_dir
except ImportError:
    from tests.real_recordings import real_data_dir

REPO = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).resolve().parent / "golden"
REAL = real_data_dir()
TIMINGS = ("proc_us", "wait_us", "transport_us")  # live diagnostics measured, not computed
REL_TOL = 1e-9  # relative, on float columns (repr round-trips exactly on one machine)
ABS_TOL = 1e-12

# Simulated inputs: name -> `sentinel simulate` arguments (10 s keeps the suite fast).
SIMS: dict[str, tuple[str, ...]] = {
    "arena_glass": ("--condition", "glass", "--trial", "0", "--seed", "11", "--duration", "10"),
    "arena_glass_t4": ("--condition", "glass", "--trial", "4", "--seed", "11",
                       "--duration", "10"),
    "arena_mirror": ("--condition", "mirror", "--trial", "1", "--seed", "11",
                     "--duration", "10"),
    "arena_clean_dropout": ("--condition", "clean", "--trial", "2", "--seed", "5",
                            "--duration", "10", "--dropout", "4:2"),
    "arena_mixed_nodepth": ("--condition", "mixed", "--trial", "0", "--seed", "3",
                            "--duration", "10", "--no-depth", "--storage", "sqlite3"),
    "office": ("--builtin", "office", "--seed", "7", "--duration", "12"),
}


@dataclass(frozen=True)
class Case:
    name: str
    bag: str  # a SIMS name or "real:<folder>"
    score: tuple[str, ...] = ()  # extra `sentinel score` arguments ({maps} expands)
    map_from: str | None = None  # build `sentinel map` of this input first, pass --map
    plain_map: bool = False
    suite: bool = False  # also in the suite's golden comparison
    batch: bool = False  # score through `sentinel batch` too (must equal score's CSV)
    live: bool = False  # the live node's core fed the bag in order (its published messages)
    tags: tuple[str, ...] = field(default=())


CASES: tuple[Case, ...] = (
    Case("glass_depth", "arena_glass", suite=True, batch=True, live=True),
    Case("glass_lidar_only", "arena_glass", ("--lidar-only",)),
    Case("glass_paper", "arena_glass", ("--profile", "paper"), suite=True),
    Case("glass_own_map", "arena_glass_t4", map_from="arena_glass", suite=True, live=True),
    Case("glass_plain_map", "arena_glass_t4", map_from="arena_glass", plain_map=True),
    Case("glass_when_map", "arena_glass_t4", ("-p", "detection.flicker.when_map:=true"),
         map_from="arena_glass"),
    Case("mirror_depth", "arena_mirror"),
    Case("dropout", "arena_clean_dropout", suite=True, live=True),
    Case("mixed_sqlite_nodepth", "arena_mixed_nodepth", batch=True),
    Case("office", "office", suite=True, live=True),
    Case("office_session", "office", ("-p", "session_map.enabled:=true"), suite=True,
         live=True),
    Case("intel", "real:intel-lab"),
    Case("intel_map", "real:intel-lab", map_from="real:intel-lab", live=True),
    Case("aces", "real:aces3", ("--lidar-only",), suite=True),
)


def _sentinel(args: Sequence[str]) -> None:
    from sentinel_slam.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main([*args, "--quiet"] if args[0] in ("simulate", "map") else list(args))
    if rc != 0:
        raise RuntimeError(f"sentinel {' '.join(args)} exited {rc}: {err.getvalue().strip()}")


class Inputs:
    """The corpus inputs, simulated on first use into `root` (kept for every case)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)

    def available(self, name: str) -> bool:
        return not name.startswith("real:") or (REAL / name[5:]).is_dir()

    def bag(self, name: str) -> Path:
        if name.startswith("real:"):
            return REAL / name[5:]
        out = self.root / "inputs" / name
        out.parent.mkdir(parents=True, exist_ok=True)
        if not out.exists():
            _sentinel(["simulate", *SIMS[name], "--out", str(out)])
        return out

    def map(self, name: str, plain: bool) -> Path:
        out = self.root / "maps" / (name.replace(":", "_") + ("_plain" if plain else ""))
        out.parent.mkdir(parents=True, exist_ok=True)
        if not out.exists():
            _sentinel(["map", str(self.bag(name)), "--out", str(out),
                       *(("--plain",) if plain else ())])
        return out


def run_case(case: Case, inputs: Inputs, out_dir: Path, with_bag: bool = True) -> dict[str, Path]:
    """Score one case into `out_dir`; returns the files it wrote by role."""
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = inputs.bag(case.bag)
    extra = list(case.score)
    files: dict[str, Path] = {}
    if case.map_from is not None:
        mdir = inputs.map(case.map_from, case.plain_map)
        extra += ["--map", str(mdir / "map.yaml")]
        files["map"] = mdir
    csv = out_dir / f"{case.name}.csv"
    args = ["score", str(bag), "--csv", str(csv), "--no-progress", "--quiet", "--force", *extra]
    if with_bag:
        files["bag"] = out_dir / f"{case.name}_out"
        args += ["--out", str(files["bag"])]
    _sentinel(args)
    files["csv"] = csv
    if case.batch:
        bdir = out_dir / f"{case.name}.batch"
        shutil.rmtree(bdir, ignore_errors=True)
        _sentinel(["batch", str(bag), "--out", str(bdir), "--csv-only", "--no-progress",
                   *extra])
        found = sorted(bdir.glob("bags/*/scans.csv"))
        if len(found) != 1:
            raise RuntimeError(f"batch of {case.name} wrote {len(found)} scans.csv")
        files["batch_csv"] = found[0]
    return files


def _bag_digests(path: Path) -> dict[str, str]:
    from rosbags.rosbag2 import Reader

    digests: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}
    with Reader(path) as reader:
        for conn, stamp, raw in reader.messages():
            h = digests.setdefault(conn.topic, hashlib.sha256())
            h.update(stamp.to_bytes(8, "little", signed=True))
            h.update(bytes(raw))
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    return {t: f"{counts[t]} {h.hexdigest()}" for t, h in sorted(digests.items())}


def _case_params(case: Case):
    """The parameters `sentinel score` would use for the case's arguments (profile, -p)."""
    import yaml

    from sentinel_slam.params import get_profile

    words = list(case.score)
    profile = words[words.index("--profile") + 1] if "--profile" in words else "deployment"
    values = {}
    for i, w in enumerate(words):
        if w == "-p":
            key, _, text = words[i + 1].partition(":=")
            values[key] = yaml.safe_load(text)
    if "--lidar-only" in words:
        raise ValueError(f"{case.name}: the live corpus path takes no --lidar-only case")
    params = get_profile(profile)
    return params.with_values(values) if values else params


def live_digests(case: Case, inputs: Inputs) -> dict[str, str]:
    """Every message the live node's core publishes, fed the bag's input topics in bag order on
    a clock at bag time (as tests/apps/test_live_vs_score.py does), digested per output key."""
    from sentinel_slam.apps.live import OUTPUTS, NodeCore
    from sentinel_slam.ros.bag import BagReader
    from sentinel_slam.ros.messages import deserialize

    params = _case_params(case)
    t = params.topics
    keys = {t.scan: "scan", t.depth: "depth", t.camera_info: "camera_info",
            t.tf_static: "tf_static", t.tf: "tf"}
    grid = None
    if case.map_from is not None:
        from sentinel_slam.ros.maps import load_map_file

        grid = load_map_file(inputs.map(case.map_from, case.plain_map) / "map.yaml")
    now = {"ns": 0}
    digests: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}

    def publish(key: str, payload) -> None:
        h = digests.setdefault(key, hashlib.sha256())
        h.update(now["ns"].to_bytes(8, "little", signed=True))
        if key == "diagnostics":  # less the processing time, the one value that is no output
            msg = deserialize(payload, OUTPUTS["diagnostics"])
            h.update(repr([(s.level, s.name, s.message, s.hardware_id,
                            [(v.key, v.value) for v in s.values if v.key not in TIMINGS])
                           for s in msg.status]).encode())
        else:
            h.update(bytes(payload))
        counts[key] = counts.get(key, 0) + 1

    core = NodeCore(params, publish, log=lambda _line: None, mono_ns=lambda: now["ns"],
                    wall_ns=lambda: now["ns"], ref_map=grid, background_maps=False)
    with BagReader(inputs.bag(case.bag)) as bag:
        end_ns = bag.end_ns
        for raw in bag.messages():
            now["ns"] = raw.timestamp_ns
            core.tick()
            key = keys.get(raw.connection.topic)
            if key is not None:
                core.handle(key, raw.data)
    now["ns"] = end_ns
    core.tick()
    return {f"live {k}": f"{counts[k]} {h.hexdigest()}" for k, h in sorted(digests.items())}


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(root: Path, cases: Iterable[Case] = CASES) -> dict[str, dict[str, str]]:
    inputs = Inputs(root / "_work")
    result: dict[str, dict[str, str]] = {}
    for case in cases:
        if not inputs.available(case.bag):
            print(f"skip {case.name}: {case.bag} not here", file=sys.stderr)
            continue
        print(f"{case.name} ...", file=sys.stderr, flush=True)
        files = run_case(case, inputs, root / "cases")
        entry = {"csv": _file_digest(files["csv"])}
        entry.update({f"bag {t}": d for t, d in _bag_digests(files["bag"]).items()})
        if "batch_csv" in files:
            entry["batch csv"] = _file_digest(files["batch_csv"])
        if "map" in files:
            for f in sorted(files["map"].iterdir()):
                entry[f"map {f.name}"] = _file_digest(f)
        if case.live:
            entry.update(live_digests(case, inputs))
        result[case.name] = entry
    (root / "digests.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    return result


def compare(a: Path, b: Path) -> list[str]:
    da = json.loads((a / "digests.json").read_text())
    db = json.loads((b / "digests.json").read_text())
    diffs = []
    for case in sorted(set(da) | set(db)):
        ea, eb = da.get(case, {}), db.get(case, {})
        for key in sorted(set(ea) | set(eb)):
            if ea.get(key) != eb.get(key):
                diffs.append(f"{case}: {key}: {ea.get(key)} != {eb.get(key)}")
    return diffs


# ---------------------------------------------------------------- the suite's comparison

DISCRETE = ("gate", "reason", "validity")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def csv_differences(expected: Path, actual: Path, limit: int = 8) -> list[str]:
    """Where two per-scan CSVs differ: header, row count, any cell (floats within REL_TOL)."""
    import csv

    with expected.open(newline="") as f:
        want = list(csv.reader(f))
    with actual.open(newline="") as f:
        got = list(csv.reader(f))
    if want[:1] != got[:1]:
        return [f"header differs: {want[:1]} != {got[:1]}"]
    if len(want) != len(got):
        return [f"{len(got) - 1} rows, expected {len(want) - 1}"]
    header = want[0]
    diffs = []
    for i, (rw, rg) in enumerate(zip(want[1:], got[1:], strict=True), start=1):
        for col, cw, cg in zip(header, rw, rg, strict=True):
            if cw == cg:
                continue
            if col not in DISCRETE and _is_number(cw) and _is_number(cg):
                fw, fg = float(cw), float(cg)
                if (math.isnan(fw) and math.isnan(fg)) or math.isclose(
                        fw, fg, rel_tol=REL_TOL, abs_tol=ABS_TOL):
                    continue
            diffs.append(f"row {i} ({rw[0]}) {col}: {cw!r} expected, got {cg!r}")
            if len(diffs) >= limit:
                return diffs
    return diffs


def write_golden(work: Path) -> None:
    inputs = Inputs(work)
    GOLDEN.mkdir(exist_ok=True)
    for case in CASES:
        if not case.suite or not inputs.available(case.bag):
            continue
        print(f"{case.name} ...", file=sys.stderr, flush=True)
        files = run_case(case, inputs, work / "cases", with_bag=False)
        shutil.copyfile(files["csv"], GOLDEN / f"{case.name}.csv")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.corpus", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("snapshot", help="score the corpus into DIR with digests.json")
    s.add_argument("dir", type=Path)
    s.add_argument("--only", nargs="*", help="case names")
    c = sub.add_parser("compare", help="what differs between two snapshots")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    g = sub.add_parser("golden", help="rewrite tests/corpus/golden/ from this tree")
    g.add_argument("--work", type=Path, default=Path("build/corpus-golden"))
    args = ap.parse_args(argv)
    if args.cmd == "snapshot":
        cases = [c for c in CASES if not args.only or c.name in args.only]
        snapshot(args.dir, cases)
        return 0
    if args.cmd == "compare":
        diffs = compare(args.a, args.b)
        for d in diffs:
            print(d)
        print("identical" if not diffs else f"{len(diffs)} differences")
        return 1 if diffs else 0
    write_golden(args.work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
