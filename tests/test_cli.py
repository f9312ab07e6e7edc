"""The CLI end to end on bundled data, and its one-line errors (exit code 2, no traceback)."""
import json
import subprocess
import sys

import pyarrow.parquet as pq
import pytest

from socialfg.cli import main

HERMES = "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "socialfg.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("command", ["demo", "evaluate", "sweep", "impute", "ties", "occlusion", "bench", "smooth",
                                     "export-bag", "train-detector", "experiment"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as ei:
        main([command, "--help"])
    assert ei.value.code == 0
    assert "usage: socialfg " + command in capsys.readouterr().out


@pytest.mark.parametrize("content,needle", [
    ("", "empty"),
    ("1 29 136.8 786.6\n", "line 1"),
    ("1 29 136.8 786.6 159.4\n1 30 abc 774.7 159.4\n", "line 2"),
    ("1 29 136.8 786.6 159.4\n1 30 nan 774.7 159.4\n", "line 2"),
], ids=["empty", "truncated", "garbled", "nan"])
def test_bad_files_give_one_line_and_exit_2(tmp_path, repo_root, content, needle):
    bad = tmp_path / "uo-050-180-180.txt"
    bad.write_text(content)
    r = run_cli("evaluate", "--data", str(bad), "--format", "hermes", "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("socialfg: error:"), r.stderr
    assert "Traceback" not in r.stderr
    assert needle in lines[0].lower()
    assert "uo-050-180-180.txt" in lines[0]


def test_unknown_format_and_missing_file(tmp_path, repo_root):
    f = tmp_path / "mystery.bin"
    f.write_bytes(b"\x00\x01garbage")
    r = run_cli("ties", "--data", str(f), "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2 and "mystery.bin" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("ties", "--data", str(tmp_path / "nope.txt"), "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2 and "nope.txt" in r.stderr and "Traceback" not in r.stderr


def test_unknown_robot_id(tmp_path, repo_root):
    r = run_cli("evaluate", "--data", HERMES, "--robot-ids", "99999", "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2 and "99999" in r.stderr and "Traceback" not in r.stderr


def test_bad_config_key(tmp_path, repo_root):
    c = tmp_path / "c.toml"
    c.write_text("[imputation]\nhypothesis = 3\n")
    r = run_cli("evaluate", "--data", HERMES, "--config", str(c), "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2 and "imputation.hypotheses" in r.stderr


@pytest.mark.slow
def test_evaluate_end_to_end(tmp_path, repo_root):
    out = tmp_path / "eval"
    r = run_cli("-q", "evaluate", "--data", HERMES, "--robots", "2", "--max-frames", "6", "--hypotheses", "3",
                "--seed", "1", "--out", str(out), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in ["dataset", "data_path", "format", "seed", "config", "robots", "n_frames", "density_mean",
                "methods", "occlusion", "timing_ms"]:
        assert key in s
    assert set(s["methods"]) == {"vanilla", "ties"}
    for m in s["methods"].values():
        assert set(m) >= {"mse", "mse_unseen", "hidden_recall", "hidden_precision", "n_virtual_mean"}
    assert set(s["occlusion"]) == {"fully_visible", "partially_occluded", "largely_occluded", "fully_occluded"}
    assert s["seed"] == 1 and len(s["robots"]) == 2 and s["format"] == "hermes"
    table = pq.read_table(out / "frames.parquet")
    cols = set(table.column_names)
    assert {"robot", "frame", "method", "h", "mse"} <= cols
    n_ties = sum(1 for m in table.column("method").to_pylist() if m == "ties")
    assert n_ties == 3 * s["n_frames"]
    assert json.loads((out / "config.json").read_text())["seed"] == 1
    assert (out / "report.png").stat().st_size > 10_000
    for key in ["detection", "tracking", "tracking_visible"]:
        assert key in s
    assert set(s["detection"]) == {"detector", "ap_0.3", "ap_0.5", "peak_f1"} and s["detection"]["detector"] == "learned"
    assert set(s["tracking"]["vanilla"]) == {"mota", "motp", "idf1", "id_switches", "hota", "deta", "assa"}
    mot = (out / "tracks" / f"robot_{s['robots'][0]}.txt").read_text().splitlines()
    assert mot and all(len(line.split(",")) == 10 for line in mot)
    assert pq.read_table(out / "tracks.parquet").num_rows == sum(
        len((out / "tracks" / f"robot_{r}.txt").read_text().splitlines()) for r in s["robots"])
    # A rerun resumes from the cache and gives the same numbers.
    r2 = run_cli("-q", "evaluate", "--data", HERMES, "--robots", "2", "--max-frames", "6", "--hypotheses", "3",
                 "--seed", "1", "--out", str(out), cwd=repo_root)
    assert r2.returncode == 0
    assert json.loads((out / "summary.json").read_text())["methods"] == s["methods"]


def test_ties_occlusion_impute_commands(tmp_path, repo_root):
    out = tmp_path / "ties"
    r = run_cli("-q", "ties", "--data", HERMES, "--out", str(out), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "ties.json").read_text())
    assert info["n_strong"] > 0 and 0 < info["entropy"]["strong"] < 1 and 0 < info["entropy"]["absent"] < 1
    assert (out / "ties.png").stat().st_size > 5_000
    r = run_cli("-q", "occlusion", "--data", HERMES, "--robots", "2", "--frame-stride", "8",
                "--out", str(tmp_path / "occ"), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    occ = json.loads((tmp_path / "occ" / "occlusion.json").read_text())
    total = sum(occ[k] for k in ("fully_visible", "partially_occluded", "largely_occluded", "fully_occluded"))
    assert total == pytest.approx(1.0)
    # impute with the model learned above (no relearning), at a frame in the middle of the path
    r = run_cli("-q", "impute", "--data", HERMES, "--robot-id", "30", "--ties", str(out / "model.npz"),
                "--hypotheses", "3", "--out", str(tmp_path / "imp"), cwd=repo_root)
    assert r.returncode == 0, r.stderr
    import numpy as np

    with np.load(tmp_path / "imp" / "hypotheses.npz") as z:
        assert z["q"].shape == (128, 128) and 0 <= z["q"].min() and z["q"].max() <= 1
        assert {"hyp0_pos", "hyp1_pos", "hyp2_pos"} <= set(z.files)
    r = run_cli("-q", "smooth", "--data", HERMES, "--robot-id", "30", "--ties", str(out / "model.npz"),
                "--hypotheses", "2", "--max-scans", "30", "--animation", "none", "--out", str(tmp_path / "sm"),
                cwd=repo_root)
    assert r.returncode == 0, r.stderr
    hyp = pq.read_table(tmp_path / "sm" / "hypotheses.parquet")
    assert {"scan_index", "rank", "h", "x", "y", "cov_xx", "cov_xy", "cov_yy", "error"} <= set(hyp.column_names)
    assert set(hyp.column("h").to_pylist()) <= {0, 1}
    for name in ("tracks", "tracks_online"):  # the offline smoother's tracks, the online fg tracker's
        tab = pq.read_table(tmp_path / "sm" / f"{name}.parquet")
        assert tab.num_rows > 0 and (tmp_path / "sm" / f"{name}.txt").exists()
    assert "wrote" in r.stdout and "animation" not in r.stdout
    r = run_cli("impute", "--data", HERMES, "--robot-id", "30", "--frame", "1", "--ties", str(out / "model.npz"),
                "--out", str(tmp_path / "imp2"), cwd=repo_root)
    assert r.returncode == 2 and "--frame 1" in r.stderr


@pytest.mark.slow
def test_train_detector_tiny_run_and_bad_checkpoint(tmp_path, repo_root):
    ckpt = tmp_path / "det.pt"
    r = run_cli("-q", "train-detector", "--data", HERMES, "--out", str(ckpt), "--scans", "40", "--epochs", "1",
                cwd=repo_root)
    assert r.returncode == 0, r.stderr
    assert ckpt.stat().st_size > 10_000
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"definitely not a checkpoint")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[detection]\ncheckpoint = "{bad}"\n')
    r = run_cli("evaluate", "--data", HERMES, "--config", str(cfg), "--robots", "1", "--max-frames", "2",
                "--out", str(tmp_path / "o"), cwd=repo_root)
    assert r.returncode == 2 and "bad.pt" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_unknown_experiment_is_a_one_line_error(capsys):
    assert main(["experiment", "fig_nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown experiment 'fig_nope'" in err and "fig_mse" in err and "Traceback" not in err


REAL_BAG = "data/real-scans/leg_tracker/positive_3_extracted.bag"


@pytest.mark.parametrize("args,needle", [
    (["--bag", "missing.bag"], "missing.bag"),
    (["--bag", REAL_BAG, "--scan-topic", "/scan"], "/training_scan"),  # lists the LaserScan topics there
    (["--bag", REAL_BAG, "--scan-topic", "/leg_cluster_positions"], "PoseArray"),
    (["--bag", REAL_BAG, "--scan-topic", "/training_scan", "--odom-topic", "/odom"], "/odom"),
    (["--bag", REAL_BAG, "--scan-topic", "/training_scan", "--tf"], "frame"),
    (["--bag", REAL_BAG, "--data", HERMES], "either --bag"),
    ([], "either --bag"),
    (["--data", HERMES], "--robot-id"),
    (["--data", HERMES, "--robot-id", "1", "--annotations", REAL_BAG], "--annotations"),
    (["--bag", REAL_BAG, "--scan-topic", "/training_scan", "--detector", "oracle"], "oracle"),
    (["--bag", REAL_BAG, "--scan-topic", "/training_scan", "--ties", "nope.npz"], "nope.npz"),
], ids=["missing", "no-topic", "wrong-type", "no-odom", "no-tf", "both", "neither", "no-robot", "data-annotations", "oracle", "no-model"])
def test_smooth_bag_user_mistakes_are_one_line(args, needle, tmp_path, repo_root):
    out = tmp_path / "o"
    r = run_cli("-q", "smooth", *args, "--out", str(out), cwd=repo_root)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("socialfg: error:") and needle in lines[0], r.stderr
    assert not out.exists() or not any(out.iterdir())  # nothing written


def test_smooth_bag_corrupted_file_is_one_line(tmp_path, repo_root):
    bad = tmp_path / "cut.bag"
    data = (repo_root / REAL_BAG).read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    r = run_cli("-q", "smooth", "--bag", str(bad), "--scan-topic", "/training_scan", "--out", str(tmp_path / "o"),
                cwd=repo_root)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "cut.bag" in r.stderr, r.stderr


def test_train_detector_with_real_bags_records_its_provenance(tmp_path, repo_root):
    """A tiny fine-tune from the shipped checkpoint with the real training bags: the checkpoint
    names its data, real bags, split, seed and the command that made it."""
    import torch

    out = tmp_path / "det.pt"
    r = run_cli("-q", "train-detector", "--data", HERMES, "--real", "data/real-scans/leg_tracker", "--init",
                "socialfg/detection/checkpoints/drspaam_small.pt", "--scans", "20", "--epochs", "1", "--out", str(out),
                cwd=repo_root)
    assert r.returncode == 0, r.stderr
    m = torch.load(out, weights_only=True)["metrics"]
    assert m["real_bags"] == "positive_3, positive_6" and m["real_points"] > 100_000
    assert "train-detector" in m["command"] and "--real" in m["command"] and m["seed"] == 0
    assert m["init"].endswith("drspaam_small.pt") and "training split" in m["split"] and m["config_hash"]


def test_train_detector_real_folder_without_training_bags_is_one_line(tmp_path, repo_root):
    r = run_cli("-q", "train-detector", "--data", HERMES, "--real", str(tmp_path), "--scans", "5", "--epochs", "1",
                "--out", str(tmp_path / "d.pt"), cwd=repo_root)
    assert r.returncode == 2 and "positive_3_extracted.bag" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_bench_rejects_a_bad_crowd_list(tmp_path, repo_root):
    r = run_cli("bench", "--crowd-sizes", "10,abc", "--frames", "1", cwd=repo_root)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().startswith("socialfg: error: --crowd-sizes") and "Traceback" not in r.stderr


@pytest.mark.slow
def test_bench_records_and_speed_tables(tmp_path, repo_root):
    """A small bench run: the issue-12 record format, the reference path measured for the graph
    stages, a plot and the README's tables."""
    out, png, md = tmp_path / "b.json", tmp_path / "b.png", tmp_path / "speed.md"
    r = run_cli("bench", "--frames", "2", "--crowd-sizes", "10", "--crowd-hypotheses", "1", "--out", str(out),
                "--plot", str(png), "--markdown", str(md), cwd=repo_root)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(out.read_text())
    keys = {"stage", "source", "people", "H", "median_ms", "p90_ms", "reference_ms"}
    assert all(set(rec) >= keys for rec in d["records"])
    by = {(rec["source"].startswith("synthetic"), rec["stage"]): rec for rec in d["records"]}
    assert by[(False, "tracking_fg")]["reference_ms"] > 0 and by[(False, "fg_graph")]["reference_ms"] > 0
    assert by[(True, "lidar")]["people"] == 10
    assert d["peak_rss_mb"]["recorded"] > 0
    assert png.stat().st_size > 10_000 and "| factor-graph tracker, per scan |" in md.read_text()
