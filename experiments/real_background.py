"""How much of the geometric detector's clutter on real scans the static-return map removes.

For each annotated ``leg_tracker`` bag (``positive_N_extracted.bag``, topic ``/training_scan``, the
walking person's legs on ``/leg_cluster_positions``), the geometric detector runs on every scan and
its detections (score >= ``detection.score_threshold``, what the tracker is fed) are filtered by
the offline static map of the full recording ``positive_N.bag`` (same stationary laser, same
frame; the extracted bag holds only the scans with the person in the annotation box). Reported per
bag: detections per scan before and after, and how often the annotated person (mean of its legs)
still has a detection within 0.5 m. Three ways to use a map are compared: ``reject`` drops
detections near a static cell of the offline map (:func:`reject_background`); ``mask`` removes the
offline map's static returns from the scan before detecting (:func:`static_points`); ``online``
rejects with the causal map of the full recording's scans up to the annotated one. A second
table runs Vanilla-MOT over the full recording with and without the map and motion confirmation
(``tracking.confirm_motion_m`` 0 and 0.5 m). Runtime: about 15 s.

    python experiments/real_background.py --out results/real_background
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from socialfg.config import BackgroundConfig, DetectionConfig, TrackingConfig
from socialfg.detection import GeometricDetector
from socialfg.detection.background import StaticReturnMap, reject_background, static_points
from socialfg.evaluation.io import write_json
from socialfg.io.bag_read import iter_messages, open_bag
from socialfg.io.bags import read_bag
from socialfg.tracking import VanillaMOT
from socialfg.types import Detections, Scan

DATA = Path("data/real-scans/leg_tracker")
#: bag number -> the full recording's scan topic
FULL_TOPIC = {3: "right_scan", 4: "right_scan", 6: "/rear_scan", 7: "/rear_scan"}
WAYS = ("", "_reject", "_mask", "_online")  # no map, offline reject, offline mask, online reject
CONFIRM_MOTION_M = (0.0, 0.5)  # tracking.confirm_motion_m compared in the tracking table
MATCH_RADIUS_M = 0.5  # the person counts as detected with a detection this close (evaluation.match_radius_m)


def annotations(path: Path) -> list[np.ndarray]:
    """Per ``/training_scan`` message, the (L, 2) annotated leg positions, laser frame.

    The PoseArray stamps are 0 (see SOURCES.md): each annotation belongs to the scan that follows
    it in bag order.
    """
    out: list[np.ndarray] = []
    pending = np.zeros((0, 2))
    with open_bag(path) as reader:
        conns = [c for c in reader.connections if c.topic in ("/training_scan", "/leg_cluster_positions")]
        for conn, _, raw in reader.messages(connections=conns):
            if conn.topic == "/leg_cluster_positions":
                msg = reader.deserialize(raw, conn.msgtype)
                pending = np.array([[p.position.x, p.position.y] for p in msg.poses]).reshape(-1, 2)
            else:
                out.append(pending)
                pending = np.zeros((0, 2))
    return out


def masked(scan: Scan, static: np.ndarray) -> Scan:
    """The scan with its static returns turned into no-returns."""
    r = np.where(static, np.inf, scan.ranges)
    return Scan(scan.t, scan.pose, scan.angles, r, scan.hit_agent)


def above(det: Detections, threshold: float) -> Detections:
    keep = det.score >= threshold
    return Detections(det.t, det.pos[keep], det.vel[keep], det.cov[keep], det.score[keep], det.track_id[keep])


def person_found(det: Detections, legs: np.ndarray) -> bool:
    """Whether a detection lies within MATCH_RADIUS_M of the annotated person (mean of the legs)."""
    return len(legs) > 0 and bool(np.any(np.linalg.norm(det.pos - legs.mean(axis=0), axis=1) <= MATCH_RADIUS_M))


def others(det: Detections, legs: np.ndarray) -> int:
    """Detections farther than MATCH_RADIUS_M from the annotated person (all of them without one)."""
    if not len(legs):
        return len(det)
    return int(np.count_nonzero(np.linalg.norm(det.pos - legs.mean(axis=0), axis=1) > MATCH_RADIUS_M))


def measure(n: int, bg: BackgroundConfig, dcfg: DetectionConfig) -> dict:
    """The numbers of one bag (module docstring)."""
    ext = read_bag(DATA / f"positive_{n}_extracted.bag", scan_topic="/training_scan")
    full = read_bag(DATA / f"positive_{n}.bag", scan_topic=FULL_TOPIC[n])
    legs = annotations(DATA / f"positive_{n}_extracted.bag")
    assert len(legs) == len(ext), (len(legs), len(ext))
    smap = StaticReturnMap.from_scans(full.scans, bg)
    # Online (causal) map: the full recording's scans up to and including each annotated scan.
    live, order = StaticReturnMap(bg), sorted(full.scans, key=lambda s: s.t)
    det = GeometricDetector(dcfg)
    rows, nxt = [], 0
    for scan, lg in zip(ext.scans, legs):
        while nxt < len(order) and order[nxt].t <= scan.t:
            live.update(order[nxt])
            nxt += 1
        d0 = above(det.detect(scan), dcfg.score_threshold)
        found = [reject_background(d0, smap, bg),
                 above(det.detect(masked(scan, static_points(scan, smap))), dcfg.score_threshold),
                 reject_background(d0, live, bg)]
        rows.append([len(d) for d in [d0, *found]] + [others(d, lg) for d in [d0, *found]]
                    + [person_found(d, lg) for d in [d0, *found]] + [len(lg) > 0])
    a = np.array(rows, dtype=float)
    n_ann = max(a[:, -1].sum(), 1.0)
    out = dict(bag=n, scans=len(ext), map_scans=len(full), static_cells=len(smap.static_cells()),
               annotated_scans=int(a[:, -1].sum()), tracking=tracking(full.scans, ext.scans, legs, smap, bg, dcfg))
    for i, key in enumerate(("det_per_scan", "other_per_scan", "person_recall")):
        for j, way in enumerate(WAYS):
            col = a[:, len(WAYS) * i + j]
            out[key + way] = float(col.sum() / n_ann if key == "person_recall" else col.mean())
    return out


def tracking(full: list[Scan], ext: list[Scan], legs: list[np.ndarray], smap: StaticReturnMap,
             bg: BackgroundConfig, dcfg: DetectionConfig) -> dict:
    """Vanilla-MOT over the full recording, with and without the offline map and motion confirmation.

    Per setting: published tracks per scan, distinct published ids, and the fraction of annotated
    scans with a published track within MATCH_RADIUS_M of the person (matched by stamp).
    """
    person = {round(s.t, 6): lg for s, lg in zip(ext, legs) if len(lg)}
    det = GeometricDetector(dcfg)
    scans = sorted(full, key=lambda s: s.t)
    raw = [above(det.detect(s), dcfg.score_threshold) for s in scans]
    out = {}
    for use_map in (False, True):
        dets = [reject_background(d, smap, bg) for d in raw] if use_map else raw
        for cm in CONFIRM_MOTION_M:
            trk = VanillaMOT(dataclasses.replace(TrackingConfig(), confirm_motion_m=cm))
            n_tracks, ids, hit, seen = 0, set(), 0, 0
            for s, d in zip(scans, dets):
                tr = trk.step(d, t=s.t)
                n_tracks, ids = n_tracks + len(tr), ids | set(tr.track_id.tolist())
                lg = person.get(round(s.t, 6))
                if lg is not None:
                    seen += 1
                    hit += bool(len(tr)) and bool(np.min(np.linalg.norm(tr.pos - lg.mean(axis=0), axis=1)) <= MATCH_RADIUS_M)
            out[f"{'map' if use_map else 'no_map'}_motion_{cm:g}"] = dict(
                tracks_per_scan=n_tracks / len(scans), ids=len(ids), person_track_recall=hit / max(seen, 1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--radius-m", type=float, default=BackgroundConfig.radius_m)
    ap.add_argument("--static-ratio", type=float, default=BackgroundConfig.static_ratio)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    bg = BackgroundConfig(enabled=True, radius_m=args.radius_m, static_ratio=args.static_ratio)
    results = [measure(n, bg, DetectionConfig(detector="geometric")) for n in FULL_TOPIC]
    print("bag scans static | detections/scan | others/scan | person recall   (each: none, reject, mask, online)")
    for r in results:
        print(f"{r['bag']:>3} {r['scans']:>5} {r['static_cells']:>6} | " + " | ".join(
            " ".join(f"{r[key + way]:.3f}" for way in WAYS)
            for key in ("det_per_scan", "other_per_scan", "person_recall")))
    print("\nVanilla-MOT on the full recording: tracks/scan, distinct ids, person track recall")
    for r in results:
        print(f"{r['bag']:>3} " + " | ".join(f"{k}: {v['tracks_per_scan']:.2f} {v['ids']} {v['person_track_recall']:.3f}"
                                            for k, v in r["tracking"].items()))
    if args.out:
        write_json(args.out / "real_background.json", dict(config=dataclasses.asdict(bg), bags=results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
