"""README table: the detectors and trackers on real LiDAR scans (``leg_tracker`` bags).

Per annotated bag (training bags positive_3, positive_6; validation bags positive_4, positive_7,
never trained or tuned on): recall of the annotated person (a detection within 0.5 m of the mean of
its legs) and the other detections per scan, at the operating threshold (``score_threshold`` 0.5),
for the geometric detector, the simulated-scan checkpoint (``drspaam_small.pt``) and the real-scan
checkpoint (``drspaam_real.pt``); then ``smooth --bag`` on the full recording (``positive_N.bag``)
with the real-scan detector and background rejection, scored on the annotated scans: detections
after rejection, Vanilla-MOT's confirmed tracks, the online fg tracker's and the offline smoother's
tracks. Runtime: about 2 minutes on one core.

    python experiments/table_real_scans.py --out results/real_scans
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from socialfg import api
from socialfg.config import load_config
from socialfg.detection import make_detector
from socialfg.detection.learned import DEFAULT_CHECKPOINT, REAL_CHECKPOINT
from socialfg.evaluation.io import write_json
from socialfg.evaluation.real_scans import (FULL_BAG_TOPIC, TRAIN_BAGS, detection_positions, read_annotated_bag,
                                            real_bag_paths, score_positions)

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "data" / "real-scans" / "leg_tracker"


def detector_rows(cfg, anns) -> list[dict]:
    rows = []
    for label, over in (("geometric", {"detector": "geometric"}),
                        ("learned, simulated scans", {"detector": "learned", "checkpoint": str(DEFAULT_CHECKPOINT)}),
                        ("learned, + real scans", {"detector": "learned", "checkpoint": str(REAL_CHECKPOINT)})):
        det = make_detector(dataclasses.replace(cfg.detection, **over))
        for name, ann in anns.items():
            s = score_positions(ann, detection_positions(det, ann, threshold=cfg.detection.score_threshold))
            rows.append({"bag": name, "part": "training" if name in TRAIN_BAGS else "validation",
                         "detector": label, **s.as_dict()})
    return rows


def smoothing_rows(cfg, anns, out: Path) -> list[dict]:
    rows = []
    model = api.load_model(None)
    for name, ann in anns.items():
        bag = BAGS / f"{name}.bag"
        s = api.smooth_bag(bag, scan_topic=FULL_BAG_TOPIC[name], model=model, cfg=cfg, out=out / name,
                           animation="none", annotations=BAGS / f"{name}_extracted.bag")
        r = s["real_scans"]
        rows.append({"bag": name, "part": "training" if name in TRAIN_BAGS else "validation",
                     "scans": s["scans"], "scored": r["scans_scored"],
                     **{f"{k}_{m}": r[k][m] for k in ("detector", "vanilla", "fg", "fg_offline")
                        for m in ("recall", "other_per_scan")},
                     "ms_per_scan": s["wall_time_s"] * 1e3 / max(1, s["scans"])})
    return rows


def markdown(det_rows: list[dict], sm_rows: list[dict]) -> str:
    f = lambda v: f"{v:.3f}"  # noqa: E731
    lines = ["| bag (part, annotated scans) | detector | recall | other detections / scan |", "|---|---|---|---|"]
    for r in det_rows:
        lines.append(f"| {r['bag']} ({r['part']}, {r['scans']}) | {r['detector']} | {f(r['recall'])} "
                     f"| {r['other_per_scan']:.2f} |")
    lines += ["", "| bag (part) | scans | detections after rejection: recall / other | Vanilla-MOT tracks "
              "| fg tracks | fg_offline tracks |", "|---|---|---|---|---|---|"]
    for r in sm_rows:
        cells = [f"{f(r[k + '_recall'])} / {r[k + '_other_per_scan']:.2f}"
                 for k in ("detector", "vanilla", "fg", "fg_offline")]
        lines.append(f"| {r['bag']} ({r['part']}) | {r['scans']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/real_scans"))
    args = ap.parse_args(argv)
    cfg = load_config()
    anns = {n: read_annotated_bag(p) for n, p in real_bag_paths(BAGS).items()}
    det_rows = detector_rows(cfg, anns)
    sm_rows = smoothing_rows(cfg, anns, args.out / "smooth")
    md = markdown(det_rows, sm_rows)
    print(md)
    write_json(args.out / "table_real_scans.json", {"detectors": det_rows, "smoothing": sm_rows})
    (args.out / "table_real_scans.md").write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
