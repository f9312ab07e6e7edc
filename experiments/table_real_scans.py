"""README table: the detectors and trackers on real LiDAR scans (``leg_tracker`` bags).

Per annotated bag (training bags positive_3, positive_6; validation bags positive_4, positive_7,
never trained or tuned on): recall of the annotated person (a detection within 0.5 m of the mean of
its legs) and the other detections per scan, at the operating threshold (``score_threshold`` 0.5),
for the geometric detector, the simulated-scan checkpoint (``drspaam_small.pt``) and the real-scan
checkpoint (``drspaam_real.pt``), without and with its memory (as ``smooth --bag`` runs it on a
still scanner: ``detection.stationary_memory_alpha``); a sweep of the score threshold of the last;
then ``smooth --bag`` on the full recording (``positive_N.bag``)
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
from socialfg.evaluation.real_scans import (FULL_BAG_TOPIC, TRAIN_BAGS, annotated_detections, detection_positions,
                                            matched_scans, read_annotated_bag, real_bag_paths, score_positions)
from socialfg.io.bags import read_bag

REPO = Path(__file__).resolve().parents[1]
BAGS = REPO / "data" / "real-scans" / "leg_tracker"


def recordings(anns) -> dict:
    """The full recording of each annotated bag (every detector sees every scan in order, as in
    ``smooth --bag``; the annotated scans are picked by stamp)."""
    return {n: read_bag(BAGS / f"{n}.bag", scan_topic=FULL_BAG_TOPIC[n]).scans for n in anns}


def detector_rows(cfg, anns, recs) -> list[dict]:
    rows = []
    for label, over in (("geometric", {"detector": "geometric"}),
                        ("learned, simulated scans", {"detector": "learned", "checkpoint": str(DEFAULT_CHECKPOINT)}),
                        ("learned, + real scans", {"detector": "learned", "checkpoint": str(REAL_CHECKPOINT)}),
                        ("learned, + real scans, memory", {"detector": "learned", "checkpoint": str(REAL_CHECKPOINT),
                                                           "use_memory": True,
                                                           "memory_alpha": cfg.detection.stationary_memory_alpha})):
        det = make_detector(dataclasses.replace(cfg.detection, **over))
        for name, ann in anns.items():
            s = score_positions(ann, detection_positions(det, ann, threshold=cfg.detection.score_threshold,
                                                         recording=recs[name]))
            rows.append({"bag": name, "part": "training" if name in TRAIN_BAGS else "validation",
                         "detector": label, **s.as_dict()})
    return rows


THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)




def threshold_rows(cfg, anns, recs) -> list[dict]:
    """Recall / other detections per scan of the real-scan detector with memory at each threshold."""
    det = make_detector(dataclasses.replace(cfg.detection, checkpoint=str(REAL_CHECKPOINT), use_memory=True,
                                            memory_alpha=cfg.detection.stationary_memory_alpha))
    rows = []
    for name, ann in anns.items():
        dets = annotated_detections(det, ann, recording=recs[name])  # once; every threshold from it
        for th in THRESHOLDS:
            s = score_positions(ann, [d.pos[d.score >= th] for d in dets])
            rows.append({"bag": name, "part": "training" if name in TRAIN_BAGS else "validation", "threshold": th,
                         **s.as_dict()})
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


def markdown(det_rows: list[dict], sm_rows: list[dict], th_rows: list[dict]) -> str:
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
    lines += ["", "| bag (part) | " + " | ".join(f"threshold {t}" for t in THRESHOLDS) + " |",
              "|---|" + "---|" * len(THRESHOLDS)]
    for name in dict.fromkeys(r["bag"] for r in th_rows):
        rs = [r for r in th_rows if r["bag"] == name]
        lines.append(f"| {name} ({rs[0]['part']}) | " + " | ".join(f"{f(r['recall'])} / {r['other_per_scan']:.2f}"
                                                              for r in rs) + " |")
    return "\n".join(lines) + "\n"


def figure(cfg, ann, smooth_dir: Path, out: Path, *, name: str = "positive_4") -> Path:
    """One annotated scan of a validation bag: the returns, the static-return map, the detections
    before and after background rejection, the offline smoother's tracks and the annotated person."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import pyarrow.parquet as pq

    from socialfg.detection.background import StaticReturnMap, reject_background

    rec = read_bag(BAGS / f"{name}.bag", scan_topic=FULL_BAG_TOPIC[name])
    det = make_detector(dataclasses.replace(cfg.detection, checkpoint=str(REAL_CHECKPOINT), use_memory=True,
                                            memory_alpha=cfg.detection.stationary_memory_alpha))
    bg = dataclasses.replace(cfg.background, enabled=True)
    static = StaticReturnMap.from_scans(rec.scans, bg)
    ks, idx = matched_scans(ann, rec.scans)
    pick = dict(zip(idx.tolist(), ks.tolist()))  # recording scan -> annotated scan
    raw = [det.detect(s) for s in rec.scans]  # in time order: the memory needs the scans before
    kept = [reject_background(d, static, bg, s) for d, s in zip(raw, rec.scans)]
    th = cfg.detection.score_threshold
    n_rej = {i: int((raw[i].score >= th).sum() - (kept[i].score >= th).sum()) for i in pick}
    i = max(n_rej, key=lambda j: (n_rej[j], -j))
    tab = pq.read_table(smooth_dir / name / "tracks.parquet").to_pydict()
    sel = np.asarray(tab["scan_index"]) == i
    fig, ax = plt.subplots(figsize=(7.5, 7))
    pts = rec.scans[i].points()
    cells = static.static_cells()
    ax.scatter(cells[:, 0], cells[:, 1], s=14, marker="s", color="0.85", label="static-return map (whole recording)")
    ax.scatter(pts[:, 0], pts[:, 1], s=3, color="k", label="LiDAR returns")
    k = kept[i].pos[kept[i].score >= th]
    r = raw[i].pos[raw[i].score >= th]
    r = r[~np.any(np.all(np.isclose(r[:, None], k[None]), axis=-1), axis=1)] if len(k) else r
    ax.scatter(r[:, 0], r[:, 1], s=70, marker="x", color="tab:red", label="detections on static returns (rejected)")
    ax.scatter(k[:, 0], k[:, 1], s=120, marker="+", color="tab:blue", label="detections kept", zorder=5)
    ax.scatter(np.asarray(tab["x"])[sel], np.asarray(tab["y"])[sel], s=160, facecolors="none", edgecolors="tab:olive",
               linewidths=2, label="tracks (offline smoother)")
    p = ann.person[pick[i]]
    ax.scatter([p[0]], [p[1]], s=120, marker="*", color="tab:green", label="annotated person (mean of legs)")
    ax.scatter([0], [0], s=80, marker=">", color="tab:green")
    ax.set_xlim(-4, 6)
    ax.set_ylim(-6, 4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (laser frame)")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{name}.bag (real, validation), scan {i}: {n_rej[i]} furniture detections rejected")
    ax.legend(loc="lower right", fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out


MEMORY_ALPHAS = (0.1, 0.2, 0.3, 0.5, 0.0)  # 0 = memory off


def memory_sweep(cfg, anns, recs) -> dict[float, float]:
    """How ``detection.stationary_memory_alpha`` was chosen: on the *training* bags only, the mean
    over them of recall - other detections per scan / 10 at the configured score threshold."""
    out = {}
    for alpha in MEMORY_ALPHAS:
        det = make_detector(dataclasses.replace(cfg.detection, checkpoint=str(REAL_CHECKPOINT), use_memory=alpha > 0,
                                                memory_alpha=alpha if alpha > 0 else cfg.detection.memory_alpha))
        vals = []
        for name in TRAIN_BAGS:
            s = score_positions(anns[name], detection_positions(det, anns[name], threshold=cfg.detection.score_threshold,
                                                                recording=recs[name]))
            vals.append(s.recall - s.other_per_scan / 10.0)
        out[alpha] = float(sum(vals) / len(vals))
        print(f"memory alpha {alpha or 'off'}: {out[alpha]:.3f}", flush=True)
    return out


SUPPORT_M = (0.0, 0.15, 0.2, 0.25)  # 0 = the centre rule alone
SUPPORT_FRACTIONS = (0.5, 0.7, 0.9)


def background_sweep(cfg, anns, recs) -> dict[tuple[float, float], float]:
    """How ``background.support_m`` and ``support_static_fraction`` were chosen: on the *training*
    bags only, the real-scan detector with memory, the offline static-return map of each recording,
    and the mean over the bags of recall - other detections per scan / 10 after rejection at the
    configured score threshold."""
    from socialfg.detection.background import StaticReturnMap, reject_background

    det = make_detector(dataclasses.replace(cfg.detection, checkpoint=str(REAL_CHECKPOINT), use_memory=True,
                                            memory_alpha=cfg.detection.stationary_memory_alpha))
    bg = dataclasses.replace(cfg.background, enabled=True)
    th = cfg.detection.score_threshold
    raw = {n: annotated_detections(det, a, recording=recs[n]) for n, a in anns.items()}
    maps = {n: StaticReturnMap.from_scans(recs[n], bg) for n in anns}
    out = {}
    for sup in SUPPORT_M:
        for frac in (SUPPORT_FRACTIONS if sup > 0 else (1.0,)):
            rule = dataclasses.replace(bg, support_m=sup, support_static_fraction=frac)
            vals = []
            for n, a in anns.items():
                kept = [reject_background(d, maps[n], rule, s) for d, s in zip(raw[n], a.scans)]
                sc = score_positions(a, [d.pos[d.score >= th] for d in kept])
                vals.append(sc.recall - sc.other_per_scan / 10.0)
            out[(sup, frac)] = float(sum(vals) / len(vals))
            label = f"support {sup} m, fraction {frac}" if sup > 0 else "centre rule"
            print(f"{label}: {out[(sup, frac)]:.4f}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/real_scans"))
    ap.add_argument("--sweep-memory", action="store_true",
                    help="only the training-bag sweep that chose detection.stationary_memory_alpha")
    ap.add_argument("--sweep-background", action="store_true",
                    help="only the training-bag sweep that chose background.support_m / support_static_fraction")
    args = ap.parse_args(argv)
    cfg = load_config()
    anns = {n: read_annotated_bag(p) for n, p in real_bag_paths(BAGS).items()}
    recs = recordings(anns)
    if args.sweep_memory:
        memory_sweep(cfg, {n: anns[n] for n in TRAIN_BAGS}, recs)
        return 0
    if args.sweep_background:
        background_sweep(cfg, {n: anns[n] for n in TRAIN_BAGS}, recs)
        return 0
    det_rows = detector_rows(cfg, anns, recs)
    th_rows = threshold_rows(cfg, anns, recs)
    sm_rows = smoothing_rows(cfg, anns, args.out / "smooth")
    # positive_5 has no annotation: it must only run through
    s5 = api.smooth_bag(BAGS / "positive_5.bag", scan_topic=FULL_BAG_TOPIC["positive_5"], model=api.load_model(None),
                        cfg=cfg, out=args.out / "smooth" / "positive_5", animation="none")
    sm_rows.append({"bag": "positive_5", "part": "unannotated", "scans": s5["scans"],
                    "people_tracked": s5["people_tracked"]["fg_offline"]})
    md = markdown(det_rows, [r for r in sm_rows if "scored" in r], th_rows)
    md += (f"\npositive_5 (no annotation): {s5['scans']} scans smoothed, "
           f"{s5['people_tracked']['fg_offline']} tracks (fg_offline).\n")
    print(md)
    write_json(args.out / "table_real_scans.json", {"detectors": det_rows, "thresholds": th_rows, "smoothing": sm_rows})
    (args.out / "table_real_scans.md").write_text(md)
    print("wrote", figure(cfg, anns["positive_4"], args.out / "smooth", args.out / "real_scan.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
