"""The README's headline claims, at a small size (2 test robots x 8 frames per recording unless
said, seed 0,
the default protocol: train 55 %, gate on validation 55-70 %, test 70-100 %):
a benchmark that fails when one stops holding. The README tables are the full-size runs."""
from __future__ import annotations

from pathlib import Path

import pytest

from socialfg.config import load_config
from socialfg.data import load_scene
from socialfg.evaluation.runner import evaluate

RAW = Path(__file__).resolve().parents[1] / "data" / "raw"
pytestmark = pytest.mark.slow


def _mse(path: Path, methods: tuple[str, ...], tmp_path: Path, model=None, *, robots: int = 2, frames: int = 8,
         hypotheses: int = 3) -> dict[str, float]:
    cfg = load_config(None, {"evaluation.max_frames": frames, "imputation.hypotheses": hypotheses})
    scene = load_scene(path, cfg=cfg.data)
    if model is not None:  # a pooled model brings no walkable prior: the target's own, as table_transfer
        from socialfg.learning import with_scene_walkable

        model = with_scene_walkable(model, scene, cfg=cfg)
    res = evaluate(scene, cfg=cfg, methods=methods, n_robots=robots, cache_dir=tmp_path / "cache", model=model)
    return {m: v["mse"] for m, v in res.summary["methods"].items()}


def test_dense_hermes_fg_beats_ties_beats_vanilla(tmp_path):
    """At the size of the README's transfer table (5 robots x 15 frames, H = 5; its "own" row):
    with 2 robots x 8 frames the fg-ties gap (0.212 vs 0.260 there) is inside the noise."""
    mse = _mse(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt", ("vanilla", "ties", "fg"), tmp_path,
               robots=5, frames=15, hypotheses=5)
    assert mse["fg"] < mse["ties"] < mse["vanilla"], mse


def test_eth_ties_equals_vanilla_the_gate_stays_closed(tmp_path):
    mse = _mse(RAW / "ETH/seq_eth/obsmat.txt", ("vanilla", "ties"), tmp_path)
    assert mse["ties"] == pytest.approx(mse["vanilla"], rel=1e-12), mse


def test_sparse_hermes_ties_never_worse_than_vanilla(tmp_path):
    mse = _mse(RAW / "HERMES/Corridor-1D/uo-050-180-180.txt", ("vanilla", "ties"), tmp_path)
    assert mse["ties"] <= mse["vanilla"] * (1 + 1e-9), mse


def test_default_model_never_worse_than_vanilla_on_a_sparse_run(tmp_path):
    """The model shipped with the package (smooth --bag's) on the sparse uo-050 and bo-075 runs.
    Not on bo-360-050-050, where it loses (1.042 x vanilla in results/transfer; docs/choices.md,
    known weak spots): this guards what the README claims, and the README states that loss."""
    from socialfg.api import load_model

    for run in ("Corridor-1D/uo-050-180-180.txt", "Corridor-2D/bo-360-075-075.txt"):
        mse = _mse(RAW / "HERMES" / run, ("vanilla", "ties"), tmp_path / run, model=load_model())
        assert mse["ties"] <= mse["vanilla"] * (1 + 1e-9), (run, mse)


def test_validation_split_evaluates_robots_of_the_validation_part_only(tmp_path):
    """evaluation.split = validation: every evaluated frame lies in the validation part, none in test."""
    from socialfg.data import protocol_split

    cfg = load_config(None, {"evaluation.max_frames": 4, "evaluation.split": "validation",
                             "data.validation_fraction": 0.1})
    scene = load_scene(RAW / "HERMES/Corridor-1D/uo-180-180-180.txt", cfg=cfg.data)
    res = evaluate(scene, cfg=cfg, methods=("vanilla",), n_robots=2)
    _, val, test = protocol_split(scene.trajectories, 0.7, 0.1)
    frames = {r["frame"] for r in res.rows}
    assert frames and all(val.frame.min() <= f <= val.frame.max() for f in frames)
    assert not frames & set(test.frame.tolist())


@pytest.mark.parametrize("run", ["Corridor-1D/uo-300-300-300", "Corridor-2D/bo-360-090-090"])
def test_offline_smoother_beats_the_online_fg_tracker_on_a_dense_run(tmp_path, run):
    """README, offline smoothing: fg_offline's IDF1 above fg's on a dense uni-directional and the
    dense bidirectional run (the README table has +5.0 to +9.6 points there; the bound here leaves
    room for 2 robots' noise: on bo-090 these robots give +4.3 with the merge of duplicate tracklets
    and +2.2 without it), and its occupancy MSE below fg's (0.143 against 0.259 x vanilla on uo-300,
    0.543 against 0.618 on bo-090 there)."""
    cfg = load_config(None, {"evaluation.max_frames": 8, "imputation.hypotheses": 2})
    scene = load_scene(RAW / "HERMES" / f"{run}.txt", cfg=cfg.data)
    res = evaluate(scene, cfg=cfg, methods=("vanilla", "fg", "fg_offline"), n_robots=2, cache_dir=tmp_path / "cache")
    tr = res.summary["tracking"]
    assert tr["fg_offline"]["idf1"] > tr["fg"]["idf1"] + 0.03, tr
    mse = {m: v["mse"] for m, v in res.summary["methods"].items()}
    assert mse["fg_offline"] < mse["fg"] < mse["vanilla"], mse
