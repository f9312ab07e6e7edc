"""The ``socialfg`` command line: a thin layer over the Python API.

Every user mistake (bad file, unknown format, bad config, unknown robot id) ends as one line
``socialfg: error: <message>`` on stderr with exit code 2; internal failures exit 1.
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

REPO_DATA = Path(__file__).resolve().parents[1] / "data" / "raw"
DEMO_DATA = REPO_DATA / "HERMES" / "Corridor-1D" / "uo-180-180-180.txt"

EPILOG = """examples:
  socialfg demo                                   # bundled HERMES run -> out/demo/report.png
  socialfg evaluate --data data/raw/ETH/seq_eth/obsmat.txt --robots 5 --out out/eth
  socialfg ties --data data/raw/UCY/zara01/annotation.vsp --out out/zara01-ties
  socialfg occlusion --data data/raw/HERMES/Corridor-2D/bo-360-090-090.txt --robots 5
  socialfg bench
  socialfg smooth --bag data/bags/uo-180_robot_176.bag --out out/smooth-bag        # a recorded robot (ROS1/ROS2)
  socialfg smooth --bag run.bag --scan-topic /front/scan --odom-topic /odom --out out/run
  socialfg smooth --data data/raw/HERMES/Corridor-1D/uo-180-180-180.txt --robot-id 176 --out out/smooth
  socialfg export-bag --data data/raw/HERMES/Corridor-1D/uo-180-180-180.txt --robot-id 176 --out out/bags
  socialfg train-detector --data data/raw/HERMES/Corridor-1D/uo-180-180-180.txt --out out/det.pt --scans 300 --epochs 1
"""


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def _add_data_args(p: argparse.ArgumentParser, *, required: bool = True, data_help: str = "") -> None:
    p.add_argument("--data", required=required, type=Path, default=None,
                   help=data_help or "trajectory file or folder (ETH obsmat.txt, UCY .vsp, HERMES .txt, "
                                     "SDD annotations.txt, CSV)")
    p.add_argument("--format", default="auto", choices=["auto", "eth", "ucy", "hermes", "sdd", "csv"],
                   help="file format; 'auto' detects it from the name and content")
    p.add_argument("--homography", type=Path, default=None,
                   help="UCY only: pixel->metre homography (default: H.txt beside the .vsp)")
    p.add_argument("--config", type=Path, default=None, help="TOML config file (see configs/default.toml)")
    p.add_argument("--seed", type=int, default=None, help="root random seed (overrides the config)")


def _add_eval_args(p: argparse.ArgumentParser, *, robots_default: int | None) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--robots", type=int, default=robots_default,
                   help="number of robots drawn (seeded) among test-split people observed long enough")
    g.add_argument("--robot-ids", type=str, default=None, help="comma-separated agent ids to replace by the robot")
    p.add_argument("--max-frames", type=int, default=None, help="cap on evaluated frames per robot (0 = all)")
    p.add_argument("--methods", type=str, default=None,
                   help="comma-separated: vanilla, pcf (pair-correlation baseline), ties, fg (factor-graph "
                        "tracker + GTSAM refinement), fg_offline (offline smoother + fg), uniform (Alg. 1's "
                        "counts at chance positions, an ablation); default: the config's evaluation.methods "
                        "(vanilla,ties)")
    p.add_argument("--hypotheses", type=int, default=None, help="H, imputed crowds per frame (paper: H samples)")
    p.add_argument("--ties", dest="ties_model", type=Path, default=None,
                   help="a social model .npz from 'socialfg ties' instead of learning on the training split")
    _add_detector_arg(p)


def _add_parallel_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parallel robots (results are identical to a serial run with the same seed)")
    g.add_argument("--workers", type=int, default=1, help="robots run in a local pool of N processes")
    g.add_argument("--backend", choices=["serial", "processes", "dask"], default=None,
                   help="where robots run (default: processes when --workers > 1, dask with --scheduler)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running dask.distributed scheduler, e.g. tcp://10.0.0.5:8786 (pip install "
                        "'socialfg[cluster]')")


def _backend(args: argparse.Namespace):
    from socialfg.api import Backend

    return Backend.of(args.workers, args.backend, args.scheduler).connect()


def _add_detector_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--detector", choices=["oracle", "geometric", "learned"], default=None,
                   help="person detector on the scans (default: the config's, 'learned'); 'oracle' reads the "
                        "ground truth and skips the tracker (ablations only)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="socialfg", formatter_class=_Formatter, epilog=EPILOG,
        description="Where are the people a robot's LiDAR cannot see? Learn social ties from a recorded "
                    "crowd, replace one pedestrian by a simulated robot, and impute the hidden people "
                    "(Amirian, Hayet, Pettre: Imputing Occluded Crowd Structures from Robot Sensing).")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars, warnings only")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("demo", formatter_class=_Formatter, help="run the whole pipeline on bundled HERMES data",
                       description="Learn ties on the first 55 % of a bundled HERMES corridor run (gate on the next 15 %), replace a few "
                                   "test-split pedestrians by a robot, and write a report to --out.")
    p.add_argument("--data", type=Path, default=DEMO_DATA, help="trajectory file")
    p.add_argument("--format", default="auto", help=argparse.SUPPRESS)
    p.add_argument("--homography", type=Path, default=None, help=argparse.SUPPRESS)
    p.add_argument("--config", type=Path, default=None, help="TOML config file")
    p.add_argument("--seed", type=int, default=None, help="root random seed")
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    _add_eval_args(p, robots_default=3)
    p.set_defaults(max_frames=25, methods="vanilla,pcf,ties,fg")

    p = sub.add_parser("evaluate", formatter_class=_Formatter, help="score vanilla vs ties on a dataset",
                       description="Writes DIR/summary.json, DIR/frames.parquet (one row per robot, frame, "
                                   "method, hypothesis), DIR/config.json and figures. Reruns with the same "
                                   "config resume from DIR/cache/.")
    _add_data_args(p)
    _add_eval_args(p, robots_default=None)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    _add_parallel_args(p)

    p = sub.add_parser("sweep", formatter_class=_Formatter, help="datasets x configs x seeds in one command",
                       description="Runs 'evaluate' for every (dataset, config, seed) cell of SPEC.toml into "
                                   "OUT/<dataset>__<config>__seed<k>/, then writes OUT/sweep.parquet and "
                                   "OUT/sweep.md (a row per cell and method). Reruns resume: finished robots are "
                                   "never recomputed, stale ones always are. The spec's layout is in the docs of "
                                   "socialfg.evaluation.sweep and the README (Sweeps).")
    p.add_argument("spec", type=Path, metavar="SPEC.toml", help="the sweep spec")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    _add_parallel_args(p)
    p.set_defaults(workers=None)

    p = sub.add_parser("impute", formatter_class=_Formatter, help="impute hidden people at one robot frame",
                       description="Replace --robot-id by the robot, run it to --frame and write q(x), the H "
                                   "hypotheses (.npz) and a figure.")
    _add_data_args(p)
    p.add_argument("--robot-id", type=int, required=True, help="agent id replaced by the robot")
    p.add_argument("--frame", type=int, default=None, help="frame (default: the middle of its test-split path)")
    p.add_argument("--hypotheses", type=int, default=None, help="H")
    p.add_argument("--ties", dest="ties_model", type=Path, default=None, help="social model .npz")
    _add_detector_arg(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")

    p = sub.add_parser("ties", formatter_class=_Formatter, help="learn the social model of a dataset",
                       description="Learns strong/absent tie histograms, the walkable prior and the "
                                   "calibration on the training split; writes model.npz, ties.json "
                                   "(counts, normalised entropies) and ties.png.")
    _add_data_args(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--no-calibration", action="store_true", help="skip the calibration fit (faster)")

    p = sub.add_parser("occlusion", formatter_class=_Formatter, help="occlusion severity of a dataset",
                       description="Replaces robots one at a time and classifies every in-range person by the "
                                   "fraction of its rays that are occluded (paper's four classes).")
    _add_data_args(p)
    p.add_argument("--robots", type=int, default=10, help="robots drawn (seeded) among all people")
    p.add_argument("--frame-stride", type=int, default=4, help="use every N-th frame of each robot")
    p.add_argument("--out", type=Path, default=None, help="write occlusion.json here")

    p = sub.add_parser("smooth", formatter_class=_Formatter, help="smooth a recorded robot run (a ROS bag) offline",
                       description="Offline smoothing with hindsight of a whole robot run: detector, online "
                                   "factor-graph tracker, then the offline smoother (tracklets broken by occlusion "
                                   "re-linked with the future scans, smoothed in both directions), then q(x) and "
                                   "H imputed crowds per scan on the smoothed tracks. Input: a ROS1 .bag or a ROS2 "
                                   "bag folder (.db3/.mcap) with sensor_msgs/LaserScan (--bag), or a simulated "
                                   "robot in a dataset (--data + --robot-id). Writes DIR/tracks.parquet and "
                                   "tracks.txt (MOTChallenge), tracks_online.*, hypotheses.parquet, occupancy.npz, "
                                   "summary.json, config.json and an animation of the robot's view.")
    p.add_argument("--bag", type=Path, default=None,
                   help="ROS1 .bag file, or ROS2 bag folder / .db3 / .mcap (read with rosbags, no ROS needed)")
    p.add_argument("--scan-topic", default="/scan", help="sensor_msgs/LaserScan topic")
    p.add_argument("--odom-topic", default=None, help="nav_msgs/Odometry topic for the robot's pose (world = odom)")
    p.add_argument("--tf", action="store_true",
                   help="pose from /tf + /tf_static (odom -> base_link -> laser frame) instead of odometry")
    p.add_argument("--max-scans", type=int, default=None, help="only the first N scans")
    p.add_argument("--background", action=argparse.BooleanOptionalAction, default=True,
                   help="with --bag: reject detections on the recording's static returns (furniture, walls) and "
                        "confirm tracks only once they moved ([background] in the config)")
    p.add_argument("--annotations", type=Path, default=None,
                   help="with --bag: an annotated bag of the same recording (leg_tracker's *_extracted.bag, legs "
                        "on /leg_cluster_positions); summary.json then scores the detector and the tracks")
    _add_data_args(p, required=False,
                   data_help="instead of --bag: a trajectory file whose --robot-id the simulated robot replaces")
    p.add_argument("--robot-id", type=int, default=None, help="with --data: agent id replaced by the robot")
    p.add_argument("--hypotheses", type=int, default=None, help="H, imputed crowds per scan")
    p.add_argument("--ties", dest="ties_model", type=Path, default=None,
                   help="social model .npz from 'socialfg ties' (default: the model shipped with socialfg for "
                        "--bag, the data's own training split for --data)")
    p.add_argument("--animation", choices=["gif", "mp4", "none"], default="gif", help="animation of the robot's view")
    _add_detector_arg(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")

    p = sub.add_parser("export-bag", formatter_class=_Formatter, help="write a simulated robot as ROS1/ROS2 bags",
                       description="Simulates the robot replacing --robot-id for its whole path and writes its "
                                   "scans (/scan), odometry (/odom), /tf and /tf_static as a ROS1 bag "
                                   "(robot_ID.bag) and a ROS2 mcap bag (robot_ID_ros2/), plus the crowd's ground "
                                   "truth (robot_ID_truth.csv), to replay in ROS tools or smooth with "
                                   "'socialfg smooth --bag'.")
    _add_data_args(p)
    p.add_argument("--robot-id", type=int, required=True, help="agent id replaced by the robot")
    p.add_argument("--max-scans", type=int, default=None, help="only the first N scans of its path")
    p.add_argument("--out", type=Path, required=True, help="output folder")

    p = sub.add_parser("train-detector", formatter_class=_Formatter, help="train the learned LiDAR person detector",
                       description="Simulates scans (noise and dropouts on) from the TRAINING split of each "
                                   "dataset, trains the DR-SPAAM-style CNN on CPU and writes a checkpoint. "
                                   "The shipped checkpoint was made with the defaults on the six HERMES runs, "
                                   "ETH seq_eth and UCY zara01 (about 10 minutes on 2 cores).")
    p.add_argument("--data", type=str, required=True, help="comma-separated trajectory files")
    p.add_argument("--out", type=Path, required=True, help="checkpoint file to write (.pt)")
    p.add_argument("--scans", type=int, default=None, help="training scans in all (config: detection.train_scans)")
    p.add_argument("--epochs", type=int, default=None, help="epochs (config: detection.train_epochs)")
    p.add_argument("--real", type=Path, default=None,
                   help="folder of annotated real bags (leg_tracker *_extracted.bag): its training bags "
                        "positive_3 and positive_6 join the simulated scans (positive_4, positive_7 validate)")
    p.add_argument("--real-weight", type=float, default=3.0, help="loss weight of a real point")
    p.add_argument("--real-person-weight", type=float, default=10.0, help="... times this for a real person point")
    p.add_argument("--init", type=Path, default=None, help="checkpoint to start from (fine-tuning)")
    p.add_argument("--temporal", action="store_true",
                   help="two-channel network: each scan and the previous one aligned by the poses (still "
                        "objects look the same in both, walking legs do not)")
    p.add_argument("--config", type=Path, default=None, help="TOML config file")
    p.add_argument("--seed", type=int, default=None, help="root random seed")

    p = sub.add_parser("experiment", formatter_class=_Formatter, help="regenerate one paper figure/table",
                       description="Runs experiments/<NAME>.py of the source checkout (each writes PNG + CSV "
                                   "under results/). 'all' runs every figure (= make figures). Arguments after "
                                   "NAME go to the script, e.g. 'socialfg experiment fig_mse --quick'.")
    p.add_argument("name", metavar="NAME", help=f"one of: {', '.join(EXPERIMENTS)}, or all")
    p.add_argument("script_args", nargs=argparse.REMAINDER, help="arguments for the script")

    p = sub.add_parser("bench", formatter_class=_Formatter, help="per-stage ms per frame at HERMES density",
                       description="Times every stage on frames with >= 30 people within 8 m of the robot "
                                   "(single thread) and prints JSON.")
    p.add_argument("--data", type=Path, default=DEMO_DATA, help="trajectory file")
    p.add_argument("--frames", type=int, default=30, help="frames to time")
    p.add_argument("--hypotheses", type=int, default=10, help="H")
    p.add_argument("--min-people", type=int, default=30, help="people within 8 m required per frame")
    p.add_argument("--crowd-sizes", default="10,30,60,100,200",
                   help="synthetic crowds: people within range, comma-separated ('' = none)")
    p.add_argument("--crowd-hypotheses", default="1,10,50", help="synthetic crowds: the H values timed")
    p.add_argument("--no-reference", action="store_true",
                   help="skip the reference path (GTSAM CustomFactors) that reference_ms measures")
    p.add_argument("--plot", type=Path, default=None, help="write the time-against-crowd-size plot here (PNG)")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here (atomically)")
    p.add_argument("--markdown", type=Path, default=None, help="write the README's Speed tables here")
    p.add_argument("--bag", type=Path, default=None,
                   help="instead: time 'smooth --bag' end to end on this bag (e.g. data/bags/uo-180_robot_176.bag, "
                        "240 scans), one core")
    p.add_argument("--scan-topic", default="/scan", help="with --bag: the LaserScan topic")
    p.add_argument("--odom-topic", default="/odom", help="with --bag: the Odometry topic ('' = none)")
    p.add_argument("--config", type=Path, default=None, help="TOML config file")
    p.add_argument("--seed", type=int, default=0, help="seed")
    _add_detector_arg(p)
    for sp in sub.choices.values():  # -q / -v also after the command (socialfg evaluate -q ...)
        sp.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS, help="more log output")
        sp.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                        help="no progress bars, warnings only")
    return parser


#: The paper's figures, in paper order (issue 5), then the README tables.
EXPERIMENTS = ("fig_occlusion", "fig_ties", "fig_entropy", "fig_mse", "fig_examples",
               "table_perception", "table_mse", "table_tracking", "table_occlusion_entropy")
FIGURES = EXPERIMENTS[:5]


def cmd_experiment(args: argparse.Namespace) -> int:
    """Run experiments/<name>.py (found beside the installed package in a source checkout)."""
    import importlib

    from socialfg.errors import InputError

    folder = Path(__file__).resolve().parents[1] / "experiments"
    if not folder.is_dir():
        raise InputError(f"no experiments/ folder at {folder}: 'socialfg experiment' needs a source checkout")
    names = FIGURES if args.name == "all" else (args.name,)
    if args.name != "all" and args.name not in EXPERIMENTS:
        raise InputError(f"unknown experiment {args.name!r}; choose from {', '.join(EXPERIMENTS)} or all")
    sys.path.insert(0, str(folder))
    for name in names:
        # imported by its own name from experiments/ (on sys.path): a parallel run's spawned workers
        # import the script's task functions by that name
        module = importlib.import_module(name)
        rc = module.main(list(args.script_args))
        if rc:
            return int(rc)
    return 0


def _progress_factory(quiet: bool):
    from tqdm import tqdm

    bars: list[Any] = []

    def factory(stage: str, total: int):
        unit = "robot" if stage == "robots" else "frame"
        bar = tqdm(total=total, desc=stage, unit=unit, disable=quiet, leave=True, file=sys.stderr)
        bars.append(bar)

        def advance(n: int = 1) -> None:
            bar.update(n)
            if bar.n >= bar.total:
                bar.close()
        return advance
    return factory


def _config(args: argparse.Namespace):
    from socialfg.config import load_config
    from socialfg.errors import InputError

    over: dict[str, Any] = {}
    if getattr(args, "seed", None) is not None:
        over["seed"] = args.seed
    if getattr(args, "hypotheses", None) is not None:
        over["imputation.hypotheses"] = args.hypotheses
    if getattr(args, "max_frames", None) is not None:
        if args.max_frames < 0:
            raise InputError(f"--max-frames: expected an integer >= 0 (0 = all frames), found {args.max_frames}")
        over["evaluation.max_frames"] = args.max_frames
    if getattr(args, "detector", None) is not None:
        over["detection.detector"] = args.detector
    return load_config(args.config, over)


def _scene(args: argparse.Namespace, cfg):
    from socialfg.data import load_scene

    return load_scene(args.data, format=args.format, homography=args.homography, cfg=cfg.data)


def _robot_ids(text: str | None) -> list[int] | None:
    from socialfg.errors import InputError

    if not text:
        return None
    try:
        ids = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise InputError(f"--robot-ids: expected comma-separated integers, found {text!r}") from exc
    twice = sorted({i for i in ids if ids.count(i) > 1})
    if twice:
        raise InputError(f"--robot-ids: robot {twice[0]} is listed more than once (each robot is evaluated once)")
    if not ids:
        raise InputError(f"--robot-ids: expected comma-separated integers, found {text!r}")
    return ids


def _methods(text: str | None) -> tuple[str, ...] | None:
    """``--methods`` as a tuple; None (not given) leaves the config's ``evaluation.methods``."""
    from socialfg.errors import InputError

    if text is None:
        return None
    methods = tuple(m.strip() for m in text.split(",") if m.strip())
    if not methods:
        raise InputError(f"--methods: expected comma-separated method names, found {text!r}")
    return methods


def cmd_evaluate(args: argparse.Namespace, *, demo: bool = False) -> int:
    from socialfg import api
    from socialfg.errors import InputError

    cfg = _config(args)
    if args.robots is not None and args.robots <= 0:
        raise InputError(f"--robots: expected a positive integer, found {args.robots}")
    backend = _backend(args) if not demo else None
    methods, robot_ids = _methods(args.methods), _robot_ids(args.robot_ids)
    api.prepare_out(args.out)  # before any computing
    scene = _scene(args, cfg)
    ties = getattr(args, "ties_model", None)
    model = api.load_model(ties) if ties is not None else None
    summary, written = api.evaluate_dataset(scene, cfg=cfg, out=args.out, methods=methods,
                                            n_robots=args.robots, robot_ids=robot_ids, model=model,
                                            progress=_progress_factory(args.quiet),
                                            figures=demo or not getattr(args, "no_figures", False),
                                            backend=backend, ties_path=ties)
    _print_table(summary)
    print("wrote " + _written_line(written))
    return 0


def _written_line(written: list[Path]) -> str:
    """The files a run wrote, per-robot track files counted rather than listed."""
    robots = [p for p in written if p.parent.name == "tracks" and p.suffix == ".txt"]
    rest = [str(p) for p in written if p not in robots]
    if robots:
        rest.append(f"{robots[0].parent}/ ({len(robots)} MOT track files)")
    return ", ".join(rest)


def _print_table(summary: dict[str, Any]) -> None:
    print(f"{summary['dataset']}: {len(summary['robots'])} robots, {summary['n_frames']} frames, "
          f"density {summary['density_mean']:.2f} /m^2")
    print(f"{'method':<10}{'MSE':>10}{'MSE unseen':>12}{'recall':>9}{'precision':>11}{'virtual':>9}")
    for m, v in summary["methods"].items():
        prec = "-" if v["hidden_precision"] is None else f"{v['hidden_precision']:.3f}"
        print(f"{m:<10}{v['mse']:>10.5f}{v['mse_unseen']:>12.5f}{v['hidden_recall']:>9.3f}{prec:>11}"
              f"{v['n_virtual_mean']:>9.2f}")


def cmd_sweep(args: argparse.Namespace) -> int:
    from socialfg.api import Backend, load_spec, prepare_out, run_sweep

    spec = load_spec(args.spec)
    backend = Backend.of(args.workers or spec.workers, args.backend, args.scheduler).connect()
    prepare_out(args.out)

    def on_cell(name: str, summary: dict[str, Any]) -> None:
        meth = summary["methods"]
        print(f"{name}: " + ", ".join(f"{m} MSE {v['mse']:.5f}" for m, v in meth.items()), flush=True)

    rows, written = run_sweep(spec, out=args.out, backend=backend, progress=_progress_factory(args.quiet),
                              on_cell=on_cell)
    print(f"{len(spec.cells())} cells, {len(rows)} rows; wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_ties(args: argparse.Namespace) -> int:
    from socialfg import api

    cfg = _config(args)
    if args.no_calibration:
        from socialfg.config import merge_config
        cfg = merge_config(cfg, {"imputation": {"calibrate": False}})
    scene = _scene(args, cfg)
    info, written = api.learn_ties(scene, cfg=cfg, out=args.out, progress=_progress_factory(args.quiet))
    ent = info["entropy"]
    print(f"{scene.name}: {info['n_strong']} strong / {info['n_absent']} absent tie samples; "
          f"normalised entropy strong {ent['strong']:.3f}, absent {ent['absent']:.3f}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_occlusion(args: argparse.Namespace) -> int:
    from socialfg import api

    from socialfg.errors import InputError

    if args.robots < 1:
        raise InputError(f"--robots: expected a positive integer, found {args.robots}")
    if args.frame_stride < 1:
        raise InputError(f"--frame-stride: expected a positive integer, found {args.frame_stride}")
    cfg = _config(args)
    scene = _scene(args, cfg)
    result, written = api.occlusion_severity(scene, cfg=cfg, robots=args.robots, frame_stride=args.frame_stride,
                                             out=args.out)
    classes = {k: result[k] for k in ("fully_visible", "partially_occluded", "largely_occluded", "fully_occluded")}
    print(" ".join(f"{k}={v:.3f}" for k, v in classes.items()) + f"  ({result['n_samples']} person-frames, "
          f"{scene.name})")
    if written:
        print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_impute(args: argparse.Namespace) -> int:
    from socialfg import api

    cfg = _config(args)
    scene = _scene(args, cfg)
    model = api.load_model(args.ties_model) if args.ties_model is not None else None
    info, written = api.impute_at(scene, args.robot_id, frame=args.frame, model=model, cfg=cfg, out=args.out,
                                  progress=_progress_factory(args.quiet))
    print(f"frame {info['frame']}: {info['n_detected']} detected, {info['n_hidden']} hidden; virtual agents per "
          "hypothesis: " + ", ".join(str(n) for n in info["n_virtual"]))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_smooth(args: argparse.Namespace) -> int:
    from socialfg import api
    from socialfg.errors import InputError

    if (args.bag is None) == (args.data is None):
        raise InputError("smooth: give either --bag PATH (a recorded robot) or --data FILE --robot-id ID "
                         "(a simulated robot)")
    cfg = _config(args)
    progress = _progress_factory(args.quiet)
    if args.bag is not None:
        if args.robot_id is not None:
            raise InputError("smooth: --robot-id goes with --data, not --bag")
        model = api.load_model(args.ties_model)
        summary = api.smooth_bag(args.bag, scan_topic=args.scan_topic, odom_topic=args.odom_topic, use_tf=args.tf,
                                 model=model, cfg=cfg, out=args.out, progress=progress, animation=args.animation,
                                 max_scans=args.max_scans, background=args.background, annotations=args.annotations)
    else:
        if args.annotations is not None:
            raise InputError("smooth: --annotations goes with --bag (a simulated robot is scored against its crowd)")
        if args.robot_id is None:
            raise InputError("smooth: --data needs --robot-id (the pedestrian the robot replaces)")
        scene = _scene(args, cfg)
        model = (api.load_model(args.ties_model) if args.ties_model is not None
                 else api.learn_on_training_split(scene, cfg=cfg, progress=_progress_factory(args.quiet)))
        summary = api.smooth_dataset(scene, args.robot_id, model=model, cfg=cfg, out=args.out, progress=progress,
                                     animation=args.animation, max_scans=args.max_scans)
    ms = summary["time_ms_per_scan"]
    print(f"{summary['source']}: {summary['scans']} scans ({summary['duration_s']:.1f} s), "
          f"{summary['people_tracked'][summary['tracks_from']]} people tracked ({summary['tracks_from']}), "
          f"{summary['virtual_agents_per_hypothesis']:.1f} imputed per hypothesis; {summary['wall_time_s']:.1f} s "
          f"({sum(ms.values()):.0f} ms per scan)")
    print("wrote " + ", ".join(summary["written"]))
    return 0


def cmd_export_bag(args: argparse.Namespace) -> int:
    from socialfg import api

    cfg = _config(args)
    scene = _scene(args, cfg)
    written = api.export_bag(scene, args.robot_id, cfg=cfg, out=args.out, max_scans=args.max_scans)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def cmd_train_detector(args: argparse.Namespace) -> int:
    import shlex

    from socialfg import api
    from socialfg.config import merge_config

    cfg = _config(args)
    over = {}
    if args.scans is not None:
        over["train_scans"] = args.scans
    if args.epochs is not None:
        over["train_epochs"] = args.epochs
    if over:
        cfg = merge_config(cfg, {"detection": over})
    last = api.train_detector_checkpoint(
        [Path(p.strip()) for p in args.data.split(",") if p.strip()], cfg=cfg, out=args.out, real=args.real,
        init=args.init, real_weight=args.real_weight, real_person_weight=args.real_person_weight,
        temporal=args.temporal,
        command="socialfg " + shlex.join(sys.argv[1:]), progress=_progress_factory(args.quiet))
    print(f"wrote {args.out}; last epoch: " + ", ".join(f"{k} {v:.4g}" for k, v in last.items()
                                                         if isinstance(v, float)))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import json

    from socialfg.evaluation.bench import run_bench

    cfg = _config(args)
    if args.bag is not None:
        from socialfg.evaluation.bench import run_smooth_bench

        result = run_smooth_bench(args.bag, cfg=cfg, scan_topic=args.scan_topic, odom_topic=args.odom_topic or None)
    else:
        sizes = _int_list(args.crowd_sizes, "--crowd-sizes")
        hyps = _int_list(args.crowd_hypotheses, "--crowd-hypotheses") or [args.hypotheses]
        result = run_bench(args.data, cfg=cfg, n_frames=args.frames, hypotheses=args.hypotheses,
                           min_people=args.min_people, crowd_sizes=sizes, crowd_hypotheses=hyps,
                           reference=not args.no_reference)
    from socialfg.evaluation.bench import write_bench_outputs

    write_bench_outputs(result, out=args.out, plot=args.plot if args.bag is None else None,
                        markdown=args.markdown if args.bag is None else None)
    print(json.dumps(result, indent=2))
    return 0


def _int_list(text: str, option: str) -> list[int]:
    """Comma-separated positive integers of an option ('' = none)."""
    from socialfg.errors import InputError

    out = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if not part.isdigit() or int(part) < 1:
            raise InputError(f"{option}: expected comma-separated positive integers, found {part!r}")
        out.append(int(part))
    return out


def _single_thread_env() -> None:
    """Benchmarks are per core: re-exec once with single-threaded BLAS/OpenMP if not already."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    if all(os.environ.get(k) == "1" for k in keys):
        return
    env = dict(os.environ, **{k: "1" for k in keys})
    os.execve(sys.executable, [sys.executable, "-m", "socialfg.cli", *sys.argv[1:]], env)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING if args.quiet else (logging.DEBUG if args.verbose > 1 else
                                                 logging.INFO if args.verbose else logging.WARNING)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if args.command == "bench" and argv is None:
        _single_thread_env()
    if args.command != "train-detector":
        # Small per-frame arrays and a small CNN: threads only add contention (measured 3.7 min vs
        # 0.5 min for the demo with a second process running). Set before numpy/torch load.
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(k, "1")
    from socialfg.errors import InputError, SocialfgError

    handlers = {"demo": lambda a: cmd_evaluate(a, demo=True), "evaluate": cmd_evaluate, "sweep": cmd_sweep, "ties": cmd_ties,
                "occlusion": cmd_occlusion, "impute": cmd_impute, "bench": cmd_bench,
                "train-detector": cmd_train_detector, "smooth": cmd_smooth, "export-bag": cmd_export_bag, "experiment": cmd_experiment}
    try:
        return handlers[args.command](args)
    except InputError as exc:
        print(f"socialfg: error: {exc}", file=sys.stderr)
        return 2
    except SocialfgError as exc:
        print(f"socialfg: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("socialfg: interrupted (completed robots are cached; rerun to resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
