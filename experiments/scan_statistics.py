"""Simulated vs real 2-D LiDAR scans: how far apart are their statistics?

Real: every full recording of ``data/real-scans/leg_tracker`` (``positive_3..7.bag``; the
``*_extracted.bag`` files hold a subset of the same scans and are left out so that no scan counts
twice), falling back to ``../shared/data/real-scans/leg_tracker`` for a bag not found there.
Simulated: robots replacing pedestrians of the HERMES corridor ``uo-180-180-180``, scanned with the
real scanner's geometry (768 rays over -135..+135 deg, 0.03-11 m) three ways: the default sensing,
clutter only (the preset's density, one layout for the scene), and ``configs/realistic.toml``.
For each statistic of :mod:`socialfg.sensing.statistics`: the KS statistic and the W1 distance
sim vs real, and the medians. The row "real 3-5 vs 6-7" compares the two real scanners / rooms
with each other: a distance below it is as close as two real environments are. ``--sweep``
varies one preset value at a time (the figures that chose the preset's values). Runtime: about
15 s (``--sweep``: about 1 minute) on one core.

    python experiments/scan_statistics.py --out results/scan_statistics [--sweep]
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from socialfg.config import SensingConfig, load_config
from socialfg.data import eligible_agents, load_scene
from socialfg.io.bags import read_bag
from socialfg.io.writers import write_json
from socialfg.sensing.clutter import clutter_layout
from socialfg.sensing.replay import scan_frames
from socialfg.sensing.statistics import (STATISTICS, compare, dropout_by_incidence, edge_veils, isolated_dropouts,
                                         noise_by_range, scan_statistics, second_differences)
from socialfg.types import Scan

sys.path.insert(0, str(Path(__file__).resolve().parent))
from datasets import DATASETS, REPO  # noqa: E402

REAL_DIRS = (REPO / "data/real-scans/leg_tracker", REPO.parent / "shared/data/real-scans/leg_tracker")
REAL_BAGS = {"positive_3.bag": "right_scan", "positive_4.bag": "right_scan", "positive_5.bag": "right_scan",
             "positive_6.bag": "/rear_scan", "positive_7.bag": "/rear_scan"}  # SOURCES.md
SCENE = "HERMES uo-180-180-180"
#: The real scanners (SOURCES.md): 768 rays, -135..+135 deg, 0.03..11 m.
SCANNER = {"n_rays": 768, "fov_deg": 270.0, "range_min_m": 0.03, "range_max_m": 11.0}
NOISE_BANDS_M = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0])
INCIDENCE_BINS_DEG = np.array([0.0, 50.0, 70.0, 80.0, 85.0, 90.0])
#: One-at-a-time sweeps around the preset (``--sweep``).
SWEEP = {
    "range_noise_std_m": [0.001, 0.0015, 0.002, 0.003, 0.005, 0.01],
    "range_noise_per_m": [0.0, 0.0003, 0.0006, 0.001, 0.002],
    "dropout_prob": [0.0, 0.0005, 0.001, 0.003, 0.01],
    "mixed_pixel_prob": [0.0, 0.05, 0.1, 0.2, 0.5],
    "grazing_dropout_deg": [60.0, 70.0, 80.0, 85.0, 90.0],
    "clutter_per_100m2": [0.0, 10.0, 30.0, 60.0],
}


def read_real(dirs: tuple[Path, ...] = REAL_DIRS) -> dict[str, list[Scan]]:
    """Scans of each real bag, by file name; each bag from the first folder that has it."""
    out = {}
    for name, topic in REAL_BAGS.items():
        path = next((d / name for d in dirs if (d / name).is_file()), None)
        if path is None:
            print(f"warning: {name} not found in {', '.join(map(str, dirs))}", file=sys.stderr)
            continue
        out[name] = list(read_bag(path, scan_topic=topic).scans)
    if not out:
        raise SystemExit(f"no real bag found in {', '.join(map(str, dirs))}")
    return out


def simulate(scene, robots: list[int], cfg: SensingConfig, *, seed: int, stride: int) -> list[Scan]:
    """Every ``stride``-th scan of each robot; one clutter layout for the scene (when on)."""
    layout = (clutter_layout(scene.trajectories, scene.obstacles, cfg=cfg, rng=np.random.default_rng([seed, 1]))
              if cfg.clutter_per_100m2 > 0 else None)
    rng = np.random.default_rng([seed, 2])
    scans = []
    for rid in robots:
        frames = scan_frames(scene.trajectories, scene.obstacles, rid, cfg=cfg, rng=rng, clutter=layout)
        scans += [f.scan for k, f in enumerate(frames) if k % stride == 0]
    return scans


def sensor_figures(scans: list[Scan]) -> dict[str, object]:
    """Pooled sensor figures: noise std per range band, isolated dropouts (all, and by incidence
    angle) and the veiled share of clean depth edges."""
    d2 = [second_differences(s.ranges) for s in scans]
    noise = noise_by_range(np.concatenate([d for d, _ in d2]), np.concatenate([r for _, r in d2]), NOISE_BANDS_M)
    iso = np.sum([isolated_dropouts(s.ranges) for s in scans], axis=0)
    veil = np.sum([edge_veils(s.ranges) for s in scans], axis=0)
    n_inc, rate_inc = dropout_by_incidence(scans, INCIDENCE_BINS_DEG)
    return {"noise_std_m_by_band": [round(float(x), 5) for x in noise],
            "isolated_dropout_rate": float(iso[0] / max(iso[1], 1)),
            "dropout_by_incidence": [round(float(x), 4) for x in rate_inc], "incidence_n": n_inc.tolist(),
            "veiled_edge_share": float(veil[0] / max(veil.sum(), 1)), "clean_edges": int(veil.sum()),
            "n_scans": len(scans)}


def table_md(rows: dict[str, dict], real_median: dict[str, float]) -> str:
    """Markdown: one row per statistic, KS / W1 / median per variant."""
    names = list(rows)
    head = "| statistic | real median | " + " | ".join(f"{n}: KS | W1 | median" for n in names) + " |"
    sep = "|---|---:|" + "---:|---:|---:|" * len(names)
    lines = [head, sep]
    for st in STATISTICS:
        cells = [f"{rows[n][st]['ks']:.3f} | {rows[n][st]['w1']:.4g} | {rows[n][st]['median_sim']:.4g}" for n in names]
        lines.append(f"| {st} | {real_median[st]:.4g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", type=Path, default=REPO / "configs/realistic.toml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--stride", type=int, default=4, help="every n-th frame of each robot (16 fps)")
    ap.add_argument("--out", type=Path, default=REPO / "results/scan_statistics")
    ap.add_argument("--sweep", action="store_true", help="also vary one preset value at a time")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()

    # 1. Real scans and their statistics (all bags pooled, and the two scanners apart).
    real = read_real()
    real_all = [s for scans in real.values() for s in scans]
    stats_real = scan_statistics(real_all)
    group_a = [s for n in ("positive_3.bag", "positive_4.bag", "positive_5.bag") for s in real.get(n, [])]
    group_b = [s for n in ("positive_6.bag", "positive_7.bag") for s in real.get(n, [])]

    # 2. The scene, robots drawn among everybody observed for >= 5 s, and the three sensings.
    scene = load_scene(DATASETS[SCENE])
    rng = np.random.default_rng(args.seed)
    elig = eligible_agents(scene.trajectories, min_duration_s=5.0)
    robots = [int(i) for i in rng.choice(elig, size=min(args.robots, len(elig)), replace=False)]
    preset = load_config(args.preset).sensing
    default = dataclasses.replace(SensingConfig(), **SCANNER)
    variants = {
        "default": default,
        "clutter only": dataclasses.replace(default, clutter_per_100m2=preset.clutter_per_100m2),
        "realistic": dataclasses.replace(preset, **SCANNER),
    }

    # 3. Simulate, compare.
    rows, figures, stats_sim = {}, {"real": sensor_figures(real_all)}, {}
    for name, cfg in variants.items():
        scans = simulate(scene, robots, cfg, seed=args.seed, stride=args.stride)
        stats_sim[name] = scan_statistics(scans)
        rows[name] = compare(stats_sim[name], stats_real)
        figures[name] = sensor_figures(scans)
    if group_a and group_b:
        rows["real 3-5 vs 6-7"] = compare(scan_statistics(group_a), scan_statistics(group_b))
    real_median = {st: float(np.median(stats_real.get(st))) for st in STATISTICS}

    sweep = {}
    if args.sweep:
        # 4. One preset value at a time; the sensor statistics that should pick it.
        base = variants["realistic"]
        for key, values in SWEEP.items():
            for v in values:
                cfg = dataclasses.replace(base, **{key: v})
                st = scan_statistics(simulate(scene, robots, cfg, seed=args.seed, stride=args.stride))
                c = compare(st, stats_real)
                sweep[f"{key}={v}"] = {k: {"ks": c[k]["ks"], "w1": c[k]["w1"]} for k in STATISTICS}
                cells = " ".join(f"{k} {c[k]['ks']:.3f}/{c[k]['w1']:.4g}" for k in STATISTICS)
                print(f"{key}={v}: {cells}", flush=True)

    # 5. Write.
    runtime = time.perf_counter() - t0
    result = {"scene": SCENE, "robots": robots, "stride": args.stride, "scanner": SCANNER,
              "real_bags": {n: len(s) for n, s in real.items()}, "real_median": real_median,
              "distances": rows, "sensor_figures": figures, "noise_bands_m": NOISE_BANDS_M.tolist(),
              "incidence_bins_deg": INCIDENCE_BINS_DEG.tolist(),
              "preset": dataclasses.asdict(preset), "sweep": sweep, "runtime_s": runtime}
    write_json(args.out / "scan_statistics.json", result)
    md = [f"# Scan statistics: simulated ({SCENE}, {len(robots)} robots) vs real (leg_tracker bags)", "",
          f"Real scans: {', '.join(f'{n} ({len(s)})' for n, s in real.items())}; simulated scans per variant: "
          f"{figures['default']['n_scans']}. KS unitless, W1 in the statistic's unit.", "",
          table_md(rows, real_median), "",
          "Sensor figures (noise std per range band " + ", ".join(
              f"{a:g}-{b:g} m" for a, b in zip(NOISE_BANDS_M[:-1], NOISE_BANDS_M[1:])) + "; pooled rates):", "",
          "| source | noise std (m) by band | isolated dropouts | dropouts by incidence "
          + ", ".join(f"{a:g}-{b:g}" for a, b in zip(INCIDENCE_BINS_DEG[:-1], INCIDENCE_BINS_DEG[1:]))
          + " deg | veiled edges |",
          "|---|---|---:|---|---:|"]
    for name, f in figures.items():
        md.append(f"| {name} | {', '.join(f'{x:.4f}' for x in f['noise_std_m_by_band'])} | "
                  f"{f['isolated_dropout_rate']:.4f} | {', '.join(f'{x:.4f}' for x in f['dropout_by_incidence'])} | "
                  f"{f['veiled_edge_share']:.3f} ({f['clean_edges']}) |")
    if sweep:
        md += ["", "Sweep (one value of the preset varied; KS / W1 vs real):", "",
               "| setting | " + " | ".join(STATISTICS) + " |", "|---|" + "---|" * len(STATISTICS)]
        for k, c in sweep.items():
            md.append(f"| {k} | " + " | ".join(f"{c[s]['ks']:.3f} / {c[s]['w1']:.4g}" for s in STATISTICS) + " |")
    md += ["", f"Runtime: {runtime:.1f} s."]
    (args.out / "scan_statistics.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
