"""The corpus through `sentinel score` (and `sentinel batch`) against the recorded per-scan CSVs
of `golden/`: gates, reasons and counts exactly, scores within the tool's REL_TOL. A change of
behaviour fails here until `python -m tests.corpus golden` rewrites them (and the commit says
why); a restructuring must not."""

from __future__ import annotations

import pytest

from .tool import CASES, GOLDEN, Inputs, csv_differences, run_case

GROUPS = {
    "arena": ("glass_depth", "glass_paper", "glass_own_map", "dropout"),
    "office": ("office", "office_session"),
    "real": ("aces",),
}
BY_NAME = {c.name: c for c in CASES}


def test_groups_cover_the_suite_cases():
    assert sorted(n for g in GROUPS.values() for n in g) == sorted(
        c.name for c in CASES if c.suite)
    assert all((GOLDEN / f"{n}.csv").is_file() for g in GROUPS.values() for n in g)


@pytest.mark.parametrize("group", sorted(GROUPS))
def test_corpus_matches_golden(group, tmp_path):
    inputs = Inputs(tmp_path / "inputs")
    cases = [BY_NAME[n] for n in GROUPS[group]]
    if not all(inputs.available(c.bag) for c in cases):
        pytest.skip("the real recordings are not beside the repository (shared/data/real)")
    problems = []
    for case in cases:
        files = run_case(case, inputs, tmp_path / "out", with_bag=False)
        problems += [f"{case.name}: {d}" for d in csv_differences(GOLDEN / f"{case.name}.csv",
                                                                   files["csv"])]
        # a second path in the same run: byte for byte
        if "batch_csv" in files and files["batch_csv"].read_bytes() != files["csv"].read_bytes():
            problems.append(f"{case.name}: sentinel batch's CSV differs from score's")
    assert not problems, "\n".join(problems)


def test_differences_are_found(tmp_path):
    """The comparison itself: a flipped gate and a moved score are reported, a last-bit
    difference is not."""
    src = (GOLDEN / "dropout.csv").read_text().splitlines()
    header = src[0].split(",")
    row = src[1].split(",")
    i_gate, i_r = header.index("gate"), header.index("r")
    same = list(row)
    same[i_r] = repr(float(row[i_r]) * (1 + 1e-13))
    moved = list(row)
    moved[i_r] = repr(float(row[i_r]) + 1e-6)
    flipped = list(row)
    flipped[i_gate] = "suppress" if row[i_gate] != "suppress" else "pass"
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(src) + "\n")
    for variant, n in ((same, 0), (moved, 1), (flipped, 1)):
        f = tmp_path / "x.csv"
        f.write_text("\n".join([src[0], ",".join(variant), *src[2:]]) + "\n")
        assert len(csv_differences(ref, f)) == n
