"""Robots in parallel (local processes, a Dask cluster) give the serial run's results; the cache
resumes finished robots and recomputes stale ones; faults (a killed worker, a corrupted entry) are
survived."""
from __future__ import annotations

import json
import logging
import os
import signal
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from socialfg.config import load_config
from socialfg.data import load_scene
from socialfg.evaluation import cache as rcache
from socialfg.evaluation import runner
from socialfg.evaluation.executor import Backend, run_tasks
from socialfg.learning import learn_model

ROOT = Path(__file__).resolve().parents[2]
HERMES = ROOT / "data/raw/HERMES/Corridor-1D/uo-050-180-180.txt"
TIMING_KEYS = {"timing_ms", "wall_time_s", "timing"}


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in d.items() if k not in TIMING_KEYS}
    return [_strip(v) for v in d] if isinstance(d, list) else d


def _strip_timing(d) -> str:
    """A summary without its timing keys (wall clock differs run to run, nothing else may), as
    JSON text: NaN (an empty reliability bin) then compares equal to NaN."""
    return json.dumps(_strip(d), sort_keys=True)


@pytest.fixture(scope="module")
def setup():
    cfg = load_config(None, {"evaluation.max_frames": 4, "imputation.hypotheses": 3, "seed": 3})
    scene = load_scene(HERMES, cfg=cfg.data)
    from socialfg.data import training_part, validation_part

    model = learn_model(training_part(scene.trajectories, cfg.data), scene, cfg=cfg,
                        rng=np.random.default_rng(0), validation=validation_part(scene.trajectories, cfg.data))
    return cfg, scene, model


def _square(shared, task):
    return shared * task


def test_run_tasks_keeps_task_order_whatever_the_completion_order():
    seen = []
    out = run_tasks(_square, 3, [5, 1, 4, 2], backend=Backend("processes", 2), on_result=lambda i, r: seen.append(i))
    assert out == [15, 3, 12, 6]
    assert sorted(seen) == [0, 1, 2, 3]
    assert run_tasks(_square, 2, [1, 2], backend=Backend()) == [2, 4]


def test_backend_rejects_bad_options():
    from socialfg.errors import InputError

    with pytest.raises(InputError, match="--workers"):
        Backend("processes", 0)
    with pytest.raises(InputError, match="--scheduler"):
        Backend("dask")
    with pytest.raises(InputError, match="--backend"):
        Backend("threads")


@pytest.mark.slow
def test_processes_give_the_serial_result(setup):
    cfg, scene, model = setup
    methods = ("vanilla", "ties", "fg")
    serial = runner.evaluate(scene, cfg=cfg, methods=methods, n_robots=3, model=model)
    pooled = runner.evaluate(scene, cfg=cfg, methods=methods, n_robots=3, model=model,
                             backend=Backend("processes", 2))
    assert _strip_timing(pooled.summary) == _strip_timing(serial.summary)
    assert [r["mse"] for r in pooled.rows] == [r["mse"] for r in serial.rows]


@pytest.mark.slow
def test_dask_cluster_gives_the_serial_result_and_survives_a_killed_worker(setup, tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg, scene, model = setup
    methods = ("vanilla", "ties")
    serial = runner.evaluate(scene, cfg=cfg, methods=methods, n_robots=4, model=model)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        on_cluster = runner.evaluate(scene, cfg=cfg, methods=methods, n_robots=4, model=model,
                                     backend=Backend("dask", scheduler=client))
        assert _strip_timing(on_cluster.summary) == _strip_timing(serial.summary)
        # Kill one worker (SIGKILL) once the first robot is done: the rest still completes.
        pids = list(client.run(os.getpid).values())
        killed = []

        def progress(stage, total):
            def advance(n=1):
                if n and not killed and stage == "robots":
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])
            return advance

        survived = runner.evaluate(scene, cfg=cfg, methods=methods, n_robots=4, model=model, progress=progress,
                                   backend=Backend("dask", scheduler=client), cache_dir=tmp_path / "cache")
        assert killed
        assert _strip_timing(survived.summary) == _strip_timing(serial.summary)


def test_cache_key_covers_contents_not_paths(setup, tmp_path):
    cfg, scene, model = setup
    key = rcache.run_key(cfg, methods=("vanilla", "ties"), scene=scene, model=model)
    rel = os.path.relpath(HERMES, Path.cwd())
    same = load_scene(rel, cfg=cfg.data)
    assert rcache.run_key(cfg, methods=("vanilla", "ties"), scene=same, model=model) == key
    # the data file edited in place: another key
    edited = tmp_path / HERMES.name
    lines = HERMES.read_text().splitlines(keepends=True)
    edited.write_text("".join(lines[: len(lines) * 2 // 3]))
    assert rcache.run_key(cfg, methods=("vanilla", "ties"), scene=load_scene(edited, cfg=cfg.data),
                          model=model) != key
    # another model sharing the calibration (other tie histograms): another key
    t = model.ties
    other = replace(model, ties=replace(t, strong=t.strong * 0.5))
    assert rcache.run_key(cfg, methods=("vanilla", "ties"), scene=scene, model=other) != key
    # a tracker's own calibration, or a fitted draw floor, is part of the model too
    c = model.calibration
    with_view = replace(model, tracker_calibrations={"fg_offline": replace(c, a=c.a * 2)})
    assert rcache.run_key(cfg, methods=("vanilla", "ties"), scene=scene, model=with_view) != key
    floored = replace(model, calibration=replace(c, draw_min_q=0.0))
    assert rcache.run_key(cfg, methods=("vanilla", "ties"), scene=scene, model=floored) != key
    # the config, the methods, the detector checkpoint
    assert rcache.run_key(replace(cfg, seed=4), methods=("vanilla", "ties"), scene=scene, model=model) != key
    assert rcache.run_key(cfg, methods=("vanilla",), scene=scene, model=model) != key
    ckpt = tmp_path / "other.pt"
    ckpt.write_bytes(b"not the shipped checkpoint")
    other_det = replace(cfg, detection=replace(cfg.detection, checkpoint=str(ckpt)))
    assert rcache.run_key(other_det, methods=("vanilla", "ties"), scene=scene, model=model) != key


@pytest.mark.slow
def test_rerun_reuses_finished_robots_and_recomputes_corrupted_ones(setup, tmp_path, monkeypatch, caplog):
    cfg, scene, model = setup
    kw = dict(cfg=cfg, methods=("vanilla", "ties"), n_robots=2, model=model, cache_dir=tmp_path)
    first = runner.evaluate(scene, **kw)
    entries = sorted(tmp_path.glob("robot_*.json"))
    assert len(entries) == 2
    calls = []
    real = runner.evaluate_robot
    monkeypatch.setattr(runner, "evaluate_robot", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = runner.evaluate(scene, **kw)
    assert calls == [] and _strip_timing(again.summary) == _strip_timing(first.summary)
    # a truncated entry: a warning, that robot recomputed, the same summary
    entries[0].write_text(entries[0].read_text()[:100])
    with caplog.at_level(logging.WARNING):
        healed = runner.evaluate(scene, **kw)
    assert len(calls) == 1 and "unreadable" in caplog.text
    assert _strip_timing(healed.summary) == _strip_timing(first.summary)
    json.loads(entries[0].read_text())  # rewritten whole
