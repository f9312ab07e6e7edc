"""Development harness of the offline smoother (method ``fg_offline``): tracking scores vs ``fg``.

Two steps, so the smoother can be tuned without re-running the detector:

1. ``cache``: per dataset, learn the ties on the training split, draw robots (seeded) eligible in
   the chosen split (``train``: the training part, first 55 % of frames, for tuning; ``test``: the last 30 %,
   looked at once for the report), run ``robot_frames`` on that split's trajectories with the fg
   tracker beside Vanilla-MOT, and store per frame the raw detections, the blind-spot grid, the
   fg and Vanilla-MOT tracks and the ground truth (scoring only) in one ``.npz`` per robot;
2. ``score``: run :class:`socialfg.pipeline.smoother.OfflineSmoother` on the cached detections and
   blind grids, and score ``fg`` and ``fg_offline`` (MOTA, MOTP, IDF1, ID switches against everyone
   within the LiDAR range, as ``evaluation.perception``), a hidden-person proxy (people Vanilla-MOT's
   tracks miss within 8 m, found by a BRIDGED track within 0.5 m) and the bridged precision (BRIDGED
   positions within 0.5 m of any real person), and two ceilings: the F1 of the tracks' detection-level
   recall and precision (IDF1 cannot exceed it) and the fraction of hidden people a raw detection saw
   within 3 s before and after (``bridgeable``: what hindsight can place; with the fraction of them a
   smoothed track covers within 0.5 m), and the *hindsight* breakdown of the hidden people as the
   evaluation counts them (Vanilla-MOT misses): detected now, detected on both sides within 3 s, on
   one side within 1 s or 3 s, or neither, with the share of each that ``fg``'s and the smoother's
   tracks cover and the track-level recall a perfect hindsight tracker would reach (every person
   detected now or on both sides covered, the rest as the better of the two covers them). ``--set name=value`` overrides an
   ``OfflineConfig`` field (tuning sweeps).

Runtime: cache about 5 s per robot (150 frames), score about 1 s per robot, on one core.

    OMP_NUM_THREADS=1 .venv/bin/python experiments/dev_offline.py cache --split train
    OMP_NUM_THREADS=1 .venv/bin/python experiments/dev_offline.py score --split train --set max_gap_s=3
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import load_config
from socialfg.data import evaluation_part, load_scene, training_part
from socialfg.evaluation.metrics import match_points
from socialfg.data import eligible_agents as eligible_robots
from socialfg.evaluation.simulation import robot_frames
from socialfg.graph.build import TieSurfaces
from socialfg.graph.tracker import GraphTracker
from socialfg.pipeline.smoother import OfflineConfig, OfflineSmoother, SmootherInput
from socialfg.ties import learn_tie_model
from socialfg.tracking.metrics import MotScorer
from socialfg.types import BlindSpotGrid, Detections, GridSpec, TrackStatus

REPO = Path(__file__).resolve().parents[1]
DATASETS = {
    "uo-180": REPO / "data/raw/HERMES/Corridor-1D/uo-180-180-180.txt",
    "uo-300": REPO / "data/raw/HERMES/Corridor-1D/uo-300-300-300.txt",
    "bo-360-090": REPO / "data/raw/HERMES/Corridor-2D/bo-360-090-090.txt",
}
ROBOT_ID_STRIDE = 10_000_000  # ids of different robots never collide in one accumulator
HIDDEN_RADIUS_M = 8.0  # the hidden-person proxy counts people within this distance (= r_nav)
MATCH_M = 0.5


def _split(scene, split: str, cfg):
    train = training_part(scene.trajectories, cfg.data)
    return train, (train if split == "train" else evaluation_part(scene.trajectories, cfg.data, split))


def _robots(traj, *, n: int, seed: int, cfg) -> list[int]:
    elig = eligible_robots(traj, min_duration_s=cfg.evaluation.min_robot_duration_s)
    rng = np.random.default_rng(seed)
    return sorted(int(i) for i in rng.choice(elig, size=min(n, len(elig)), replace=False))


def cache(args, cfg) -> None:
    out = Path(args.cache) / args.split
    out.mkdir(parents=True, exist_ok=True)
    for name in args.datasets:
        # 1. Load, split, learn the ties on the training split.
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        train, traj = _split(scene, args.split, cfg)
        surfaces = TieSurfaces.from_model(learn_tie_model(train, cfg=cfg.ties))
        robots = _robots(traj, n=args.robots, seed=args.seed, cfg=cfg)
        for rid, rng in zip(robots, np.random.default_rng(args.seed).spawn(len(robots))):
            # 2. One robot: every frame's inputs of the smoother and the fg tracker's tracks.
            frames = traj.frame[traj.agent_id == rid][: args.frames]
            rows = {k: [] for k in ("det", "fg", "van", "gt")}
            t, rpos, origin, unseen, free = [], [], [], [], []
            grid = None
            t0 = time.perf_counter()
            for f, obs in enumerate(robot_frames(traj, scene.obstacles, rid, cfg=cfg, rng=rng, frame_filter=frames,
                                                 extra_trackers={"fg": GraphTracker.from_config(cfg, surfaces)})):
                raw = obs.raw_detections
                t.append(obs.t)
                rpos.append(obs.robot_pos)
                grid = obs.blind.grid
                origin.append(grid.origin)
                unseen.append(np.packbits(obs.blind.p_unseen >= 0.5))
                free.append(np.packbits(obs.blind.seen_free))
                rows["det"].append(np.column_stack([np.full(len(raw), f), raw.pos, raw.score]))
                fg = obs.beliefs["fg"].detections
                rows["fg"].append(np.column_stack([np.full(len(fg), f), fg.track_id, fg.pos]))
                van = obs.detections
                rows["van"].append(np.column_stack([np.full(len(van), f), van.track_id, van.pos]))
                rows["gt"].append(np.column_stack([np.full(len(obs.gt_id), f), obs.gt_id, obs.gt_pos]))
            np.savez_compressed(out / f"{name}_robot{rid}.npz", t=np.asarray(t), robot_pos=np.asarray(rpos),
                                origin=np.asarray(origin), unseen=np.asarray(unseen), free=np.asarray(free),
                                shape=np.asarray(grid.shape), cells_per_m=grid.cells_per_m,
                                **{k: np.concatenate(v).reshape(-1, v[0].shape[1]) for k, v in rows.items()})
            print(f"{name} robot {rid}: {len(t)} frames, {time.perf_counter() - t0:.1f} s", flush=True)


def _by_frame(rows: np.ndarray, n: int) -> list[np.ndarray]:
    idx = rows[:, 0].astype(np.int64)
    return np.split(rows, np.searchsorted(idx, np.arange(1, n)))


def _as_detections(t: float, det: np.ndarray) -> Detections:
    m = len(det)
    return Detections(t, det[:, 1:3], np.zeros((m, 2)), np.broadcast_to(np.eye(2) * 0.0225, (m, 2, 2)), det[:, 3],
                      np.full(m, -1))


def load_run(path: Path, *, threshold: float) -> dict:
    """One cached robot run: the smoother's inputs (detections at or above ``threshold``, the rest
    as weak ones: the smoother keeps those at or above ``offline.weak_score``) and what scoring needs."""
    z = np.load(path)
    n = len(z["t"])
    shape = tuple(int(s) for s in z["shape"])
    cpm = float(z["cells_per_m"])
    steps = []
    for f, raw in enumerate(_by_frame(z["det"], n)):
        det = raw[raw[:, 3] >= threshold]
        weak = raw[raw[:, 3] < threshold]
        grid = GridSpec(z["origin"][f], cpm, shape)
        size = shape[0] * shape[1]
        unseen = np.unpackbits(z["unseen"][f])[:size].reshape(shape).astype(np.float64)
        free = np.unpackbits(z["free"][f])[:size].reshape(shape).astype(bool)
        t = float(z["t"][f])
        steps.append(SmootherInput(t, _as_detections(t, det), BlindSpotGrid(grid, unseen, free),
                                   _as_detections(t, weak)))
    return {"steps": steps, "robot_pos": z["robot_pos"], "fg": _by_frame(z["fg"], n), "van": _by_frame(z["van"], n),
            "gt": _by_frame(z["gt"], n), "name": path.stem}


class Hota:
    """HOTA (Luiten et al. 2021, ``trackeval``) with a binary similarity: 1 within 0.5 m, else 0, so
    it scores detection and association at the same match radius as the CLEAR-MOT and ID metrics
    (HOTA = sqrt(DetA * AssA) at every alpha). One sequence per robot, combined by ``trackeval``."""

    def __init__(self) -> None:
        self.seqs: list[dict] = []
        self._new()

    def _new(self) -> None:
        self._frames: list[tuple] = []

    def add(self, gt_id, gt_pos, hyp_id, hyp_pos) -> None:
        self._frames.append((np.asarray(gt_id), np.asarray(gt_pos), np.asarray(hyp_id), np.asarray(hyp_pos)))

    def end_sequence(self) -> None:
        if not self._frames:
            return
        gmap = {g: i for i, g in enumerate(np.unique(np.concatenate([f[0] for f in self._frames])))}
        hmap = {h: i for i, h in enumerate(np.unique(np.concatenate([f[2] for f in self._frames])))}
        data = {"num_timesteps": len(self._frames), "num_gt_ids": len(gmap), "num_tracker_ids": len(hmap),
                "num_gt_dets": sum(len(f[0]) for f in self._frames),
                "num_tracker_dets": sum(len(f[2]) for f in self._frames), "gt_ids": [], "tracker_ids": [],
                "similarity_scores": []}
        for g, gp, h, hp in self._frames:
            data["gt_ids"].append(np.array([gmap[x] for x in g.tolist()], dtype=int))
            data["tracker_ids"].append(np.array([hmap[x] for x in h.tolist()], dtype=int))
            d = np.linalg.norm(gp.reshape(-1, 1, 2) - hp.reshape(1, -1, 2), axis=-1)
            data["similarity_scores"].append((d <= MATCH_M).astype(float))
        self.seqs.append(data)
        self._new()

    def summary(self) -> dict:
        from trackeval.metrics import HOTA

        metric = HOTA()
        res = metric.combine_sequences({str(i): metric.eval_sequence(d) for i, d in enumerate(self.seqs)})
        return {"hota": float(np.mean(res["HOTA"])), "deta": float(np.mean(res["DetA"])),
                "assa": float(np.mean(res["AssA"]))}


class Scores:
    """MOT scores of one method plus the hidden-person proxy, pooled over robots."""

    def __init__(self, hota: bool = False) -> None:
        self.mot = MotScorer(max_dist_m=MATCH_M)
        self.hota = Hota() if hota else None
        self.n_hidden = self.n_found = self.n_bridged = self.n_bridged_near = self.n_bridged_hidden = 0

    def add(self, gt_id, gt_pos, in_range, hyp_id, hyp_pos, *, hidden=None, bridged=None) -> None:
        self.mot.add_frame(gt_id[in_range], gt_pos[in_range], hyp_id, hyp_pos)
        if self.hota is not None:
            self.hota.add(gt_id[in_range], gt_pos[in_range], hyp_id, hyp_pos)
        if hidden is None:
            return
        bp = hyp_pos[bridged]
        h = gt_pos[hidden]
        ia, _ = match_points(h, bp, radius_m=MATCH_M)
        self.n_hidden += len(h)
        self.n_found += len(ia)
        self.n_bridged += len(bp)
        self.n_bridged_hidden += len(ia)
        if len(bp) and len(gt_pos):
            d = np.linalg.norm(bp[:, None] - gt_pos[None], axis=-1).min(axis=1)
            self.n_bridged_near += int(np.sum(d <= MATCH_M))

    def summary(self) -> dict:
        s = self.mot.summary()
        s.update(_id_ceiling(self.mot))
        if self.hota is not None:
            s.update(self.hota.summary())
        s["hidden_recall"] = self.n_found / self.n_hidden if self.n_hidden else 0.0
        s["hidden_precision"] = self.n_bridged_hidden / self.n_bridged if self.n_bridged else 0.0
        s["bridged_precision"] = self.n_bridged_near / self.n_bridged if self.n_bridged else 0.0
        s["n_bridged"] = self.n_bridged
        return s


def _id_ceiling(mot: MotScorer) -> dict:
    """Detection-level recall and precision of the tracks and IDR / IDP: IDF1 cannot exceed the
    F1 of recall and precision (perfect identities), so ``f1_ceiling`` bounds what re-linking alone
    can gain."""
    import motmetrics

    if mot.n_frames == 0:
        return {}
    row = motmetrics.metrics.create().compute(mot._acc, metrics=["recall", "precision", "idr", "idp"], name="a").loc["a"]
    out = {k: float(row[k]) for k in ("recall", "precision", "idr", "idp")}
    out["f1_ceiling"] = 2 * out["recall"] * out["precision"] / max(1e-12, out["recall"] + out["precision"])
    return out


def _detected(run: dict) -> tuple[np.ndarray, dict[int, list[float]], list[np.ndarray]]:
    """Scan times, the times each person had a raw detection within 0.5 m, and per scan the indices
    (into ``run["gt"][f]``) of the people detected."""
    t = np.array([s.t for s in run["steps"]])
    seen: dict[int, list[float]] = {}
    matched = []
    for f, step in enumerate(run["steps"]):
        gt = run["gt"][f]
        ia, _ = match_points(gt[:, 2:4], step.detections.pos, radius_m=MATCH_M)
        for g in gt[ia, 1].astype(np.int64):
            seen.setdefault(int(g), []).append(t[f])
        matched.append(ia)
    return t, seen, matched


def _near_robot(run: dict, f: int) -> np.ndarray:
    return np.linalg.norm(run["gt"][f][:, 2:4] - run["robot_pos"][f], axis=1) <= HIDDEN_RADIUS_M


def _bridgeable(run: dict, out: list, detected: tuple, *, window_s: float = 3.0) -> tuple[int, int, int]:
    """Hidden people (within 8 m, no raw detection within 0.5 m) that a detection saw within
    ``window_s`` before *and* after: the ones hindsight can place. ``detected``: :func:`_detected`
    of the run. Returns (hidden, bridgeable, bridgeable with a smoothed track within 0.5 m)."""
    t, seen, matched = detected
    n_h = n_b = n_c = 0
    for f, ia in enumerate(matched):
        gt = run["gt"][f]
        h = _near_robot(run, f)
        h[ia] = False
        for i in np.flatnonzero(h):
            n_h += 1
            ts = np.asarray(seen.get(int(gt[i, 1]), []))
            if not (np.any((ts < t[f]) & (ts >= t[f] - window_s)) and np.any((ts > t[f]) & (ts <= t[f] + window_s))):
                continue
            n_b += 1
            pos = out[f].pos
            n_c += bool(len(pos) and np.linalg.norm(pos - gt[i, 2:4], axis=1).min() <= MATCH_M)
    return n_h, n_b, n_c


HINDSIGHT_CLASSES = ("detected now", "both sides 3 s", "one side 1 s", "one side 3 s", "neither")


def _hindsight_ceiling(run: dict, out: list, detected: tuple) -> np.ndarray:
    """What hindsight can add to the hidden-person recall through tracks alone.

    Hidden as in the evaluation (people within 8 m that Vanilla-MOT's tracks miss). Each hidden
    person of each frame falls into one class of ``HINDSIGHT_CLASSES`` by the raw detections of that
    person (``detected``: :func:`_detected` of the run): detected in this scan; detected within 3 s
    before *and* after (what a smoother can bridge); on one side only, within 1 s or within 3 s
    (what a coast can reach); neither. Returns (5, 3) int counts per class: hidden, covered by a
    smoothed track within 0.5 m, covered by an fg track within 0.5 m."""
    t, seen, matched = detected
    counts = np.zeros((len(HINDSIGHT_CLASSES), 3), np.int64)
    for f, ia in enumerate(matched):
        gt = run["gt"][f]
        now = set(gt[ia, 1].astype(np.int64).tolist())
        h = _near_robot(run, f)
        h[match_points(gt[:, 2:4], run["van"][f][:, 2:4], radius_m=MATCH_M)[0]] = False
        for i in np.flatnonzero(h):
            g = int(gt[i, 1])
            dt = np.asarray(seen.get(g, [])) - t[f]
            if g in now:
                c = 0
            elif np.any((dt < 0) & (dt >= -3.0)) and np.any((dt > 0) & (dt <= 3.0)):
                c = 1
            elif np.any((np.abs(dt) <= 1.0) & (dt != 0)):
                c = 2
            elif np.any((np.abs(dt) <= 3.0) & (dt != 0)):
                c = 3
            else:
                c = 4
            counts[c, 0] += 1
            for col, pos in ((1, out[f].pos), (2, run["fg"][f][:, 2:4])):
                counts[c, col] += bool(len(pos) and np.linalg.norm(pos - gt[i, 2:4], axis=1).min() <= MATCH_M)
    return counts


def _override(text: str) -> tuple[str, object]:
    name, value = text.split("=", 1)
    kind = type(getattr(OfflineConfig(), name))
    if kind is bool:
        return name, value.lower() in ("1", "true", "yes")
    return name, kind(value)


def score(args, cfg) -> dict:
    offline = OfflineConfig(**dict(_override(s) for s in args.set))
    results = {}
    for name in args.datasets:
        scene = load_scene(DATASETS[name], cfg=cfg.data)
        train = training_part(scene.trajectories, cfg.data)
        surfaces = TieSurfaces.from_model(learn_tie_model(train, cfg=cfg.ties))
        sc = {"fg": Scores(args.hota), "fg_offline": Scores(args.hota)}
        ms = []
        ceiling = np.zeros(3, np.int64)
        hindsight = np.zeros((len(HINDSIGHT_CLASSES), 3), np.int64)
        for r, path in enumerate(sorted((Path(args.cache) / args.split).glob(f"{name}_robot*.npz"))):
            run = load_run(path, threshold=cfg.detection.score_threshold)
            smoother = OfflineSmoother(cfg, offline, surfaces)
            t0 = time.process_time()  # CPU time: the machine is shared, wall time is not ours
            out = smoother.smooth(run["steps"])
            ms.append(1e3 * (time.process_time() - t0) / max(1, len(out)))
            off = r * ROBOT_ID_STRIDE
            for f, tr in enumerate(out):
                gt = run["gt"][f]
                gid, gpos = gt[:, 1].astype(np.int64) + off, gt[:, 2:4]
                in_range = np.linalg.norm(gpos - run["robot_pos"][f], axis=1) <= cfg.sensing.range_max_m
                van = run["van"][f]
                hidden = np.ones(len(gpos), bool)
                hidden[match_points(gpos, van[:, 2:4], radius_m=MATCH_M)[0]] = False
                hidden &= np.linalg.norm(gpos - run["robot_pos"][f], axis=1) <= HIDDEN_RADIUS_M
                fg = run["fg"][f]
                sc["fg"].add(gid, gpos, in_range, fg[:, 1].astype(np.int64) + off, fg[:, 2:4])
                near = np.linalg.norm(tr.pos - run["robot_pos"][f], axis=1) <= HIDDEN_RADIUS_M
                sc["fg_offline"].add(gid, gpos, in_range, tr.track_id + off, tr.pos, hidden=hidden,
                                     bridged=(tr.status == TrackStatus.BRIDGED) & near)
            detected = _detected(run)
            ceiling += _bridgeable(run, out, detected)
            hindsight += _hindsight_ceiling(run, out, detected)
            for v in sc.values():
                if v.hota is not None:
                    v.hota.end_sequence()
        results[name] = {k: v.summary() for k, v in sc.items()}
        results[name]["bridgeable_frac"] = float(ceiling[1] / max(1, ceiling[0]))
        results[name]["bridgeable_covered"] = float(ceiling[2] / max(1, ceiling[1]))
        n = max(1, int(hindsight[:, 0].sum()))
        results[name]["hindsight"] = {c: {"share": float(hindsight[k, 0] / n),
                                          "covered_fg_offline": float(hindsight[k, 1] / max(1, hindsight[k, 0])),
                                          "covered_fg": float(hindsight[k, 2] / max(1, hindsight[k, 0]))}
                                      for k, c in enumerate(HINDSIGHT_CLASSES)}
        # perfect hindsight: every person detected now or on both sides covered, the rest as the
        # better of the two trackers covers them
        results[name]["track_recall"] = {"fg": float(hindsight[:, 2].sum() / n),
                                         "fg_offline": float(hindsight[:, 1].sum() / n),
                                         "perfect_hindsight": float((hindsight[:2, 0].sum()
                                                                     + hindsight[2:, 1:].max(axis=1).sum()) / n)}
        results[name]["ms_per_scan"] = float(np.mean(ms)) if ms else 0.0
        results[name]["ms_per_scan_max"] = float(np.max(ms)) if ms else 0.0
    keys = ("idf1", "mota", "motp", "id_switches")
    for name, res in results.items():
        a, b = res["fg"], res["fg_offline"]
        print(f"{name:11s} " + " ".join(f"{k} {a[k]:.3f}->{b[k]:.3f}" if k != "id_switches" else f"idsw {a[k]}->{b[k]}"
                                       for k in keys)
              + f" | hid R {b['hidden_recall']:.3f} P {b['hidden_precision']:.3f} brP {b['bridged_precision']:.3f}"
              f" n {b['n_bridged']} | {res['ms_per_scan']:.1f} ms/scan (max {res['ms_per_scan_max']:.1f})"
              + f" | F1 ceiling {b['f1_ceiling']:.3f} bridgeable {res['bridgeable_frac']:.3f} "
              f"(covered {res['bridgeable_covered']:.3f})"
              + (f" | HOTA {a['hota']:.3f}->{b['hota']:.3f} AssA {a['assa']:.3f}->{b['assa']:.3f}" if "hota" in a else ""))
        tr = res["track_recall"]
        print(f"{'':11s} hindsight (share: covered fg -> fg_offline) "
              + ", ".join(f"{c} {v['share']:.3f}: {v['covered_fg']:.2f} -> {v['covered_fg_offline']:.2f}"
                          for c, v in res["hindsight"].items())
              + f" | track recall fg {tr['fg']:.3f}, fg_offline {tr['fg_offline']:.3f}, "
                f"perfect hindsight {tr['perfect_hindsight']:.3f}")
    mean = {k: float(np.mean([r["fg_offline"][k] - r["fg"][k] for r in results.values()])) for k in ("idf1", "mota")}
    print(f"mean gain: IDF1 {mean['idf1']:+.4f} MOTA {mean['mota']:+.4f}; "
          f"bridged P {np.mean([r['fg_offline']['bridged_precision'] for r in results.values()]):.3f}")
    return results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("command", choices=("cache", "score"))
    p.add_argument("--split", choices=("train", "validation", "test"), default="train")
    p.add_argument("--datasets", nargs="+", default=list(DATASETS), choices=list(DATASETS))
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None)
    p.add_argument("--cache", default="/tmp/socialfg_dev_offline")
    p.add_argument("--set", nargs="+", action="extend", default=[],
                   help="OfflineConfig overrides, name=value (several after one --set, or --set repeated)")
    p.add_argument("--out", default=None, help="write the scores as JSON here")
    p.add_argument("--hota", action="store_true", help="also HOTA / DetA / AssA (trackeval)")
    args = p.parse_args(argv)
    cfg = load_config(args.config)
    if args.command == "cache":
        cache(args, cfg)
        return 0
    res = score(args, cfg)
    if args.out:
        Path(args.out).write_text(json.dumps({"set": args.set, "split": args.split, "results": res}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
