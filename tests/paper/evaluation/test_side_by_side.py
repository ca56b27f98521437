"""The evaluation report puts raw, the paper's gate, the map-aware mask and the map-less mask
side by side (APE, phantom cells, lost wall cells), and evaluates the map-less mask by
default."""

from __future__ import annotations

import json

from sentinel_slam.cli import main
from sentinel_slam.paper.evaluation.streams import DEFAULT_STREAMS


def test_default_streams_include_both_masks():
    assert {"raw", "gated", "mask", "mask_mapless"} <= set(DEFAULT_STREAMS)


def test_report_lists_the_four_streams_side_by_side(tmp_path):
    out = tmp_path / "ev"
    assert main(["evaluate", "--out", str(out), "--conditions", "glass", "--trials", "1",
                 "--duration", "4", "--streams", "raw,gated,mask,mask_mapless", "--jobs", "1",
                 "--quiet"]) == 0
    doc = json.loads((out / "summary.json").read_text())
    s = doc["conditions"]["glass"]["streams"]
    line = next(x for x in (out / "report.md").read_text().splitlines()
                if "**glass, side by side**" in x)
    assert "raw / paper gate / map-aware mask / map-less mask" in line
    phantom = " / ".join(f"{s[k]['map']['phantom_cells']:.1f}"
                         for k in ("raw", "gated", "mask", "mask_mapless"))
    assert f"phantom cells {phantom}," in line
    ape = " / ".join(f"{100 * s[k]['ape_trans_m']['rmse']:.2f}"
                     for k in ("raw", "gated", "mask", "mask_mapless"))
    assert f"APE RMSE {ape} cm" in line
