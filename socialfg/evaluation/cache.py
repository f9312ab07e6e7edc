"""The per-robot result cache of ``socialfg evaluate`` (``OUT/cache/``): resume without recomputing,
recompute whenever anything that changes a robot's result changed.

The key of a run covers everything a robot's result depends on:
- the scene's *contents* (trajectory arrays and obstacles as loaded: an edit of the data file, a
  homography or a resampling changes it; a relative and an absolute path to one file do not);
- the social model's arrays (tie histograms, calibration and gate, walkable prior, PCF target)
  and the PCF model the ``pcf`` method uses;
- the detector checkpoint's bytes (learned detector);
- the code: a digest of every source file of the package;
- the resolved config (which holds the seed) and the methods.

An entry is ``robot_<id>_<key>.npz`` (the perception log) and ``.example.pkl`` (the frame the
report figure may show) written first and ``robot_<id>_<key>.json`` (rows and per-robot extras)
written last: the JSON is the commit mark; all are written atomically. An entry that cannot be read (truncated, corrupted, another layout)
is a miss: a warning, and the robot is recomputed.
"""
from __future__ import annotations

import hashlib
import json
import logging
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from socialfg.config import Config, to_dict
from socialfg.types import Scene, SocialModel

log = logging.getLogger(__name__)

CACHE_VERSION = 6  # bump when the cached per-robot files change layout


class _Digest:
    """SHA-256 over arrays (dtype, shape and bytes) and JSON-able values, in the order added."""

    def __init__(self) -> None:
        self._h = hashlib.sha256()

    def array(self, a: Any) -> _Digest:
        a = np.ascontiguousarray(a)
        self._h.update(f"{a.dtype.str}{a.shape}".encode())
        self._h.update(a.tobytes())
        return self

    def value(self, v: Any) -> _Digest:
        self._h.update(json.dumps(v, sort_keys=True, default=str).encode())
        return self

    def hex(self, n: int = 16) -> str:
        return self._h.hexdigest()[:n]


def scene_digest(scene: Scene) -> str:
    """The loaded contents of ``scene`` (not its path)."""
    tr = scene.trajectories
    d = _Digest().value([scene.name, scene.format, float(tr.fps)])
    for a in (tr.frame, tr.t, tr.agent_id, tr.pos, tr.vel, scene.obstacles.segments):
        d.array(a)
    return d.hex()


def _calibration_values(c) -> list:
    """The numbers of a :class:`~socialfg.types.Calibration` a result depends on (the floor only when
    the model has its own, so that models without one keep their digest)."""
    out = [c.a, c.b, c.label_radius_m, c.kernel_sigma_m, c.gate_min_density, c.target, list(c.context)]
    return out if c.draw_min_q is None else [*out, float(c.draw_min_q)]


def model_digest(model: SocialModel | None, pcf_model: Any = None) -> str:
    """Every array and number of the social model that a result can depend on (not its provenance)."""
    d = _Digest()
    if model is not None:
        t, c = model.ties, model.calibration
        for a in (t.r_edges, t.theta_edges, t.strong, t.absent):
            d.array(a)
        d.value([t.padding, t.n_strong, t.n_absent, *_calibration_values(c)])
        for name in sorted(model.tracker_calibrations):  # fg_offline's results depend on its own calibration
            d.value([name, *_calibration_values(model.tracker_calibrations[name])])
        if model.walkable is not None:
            w = model.walkable
            d.array(w.grid.origin).value(float(w.grid.cells_per_m)).array(w.mask)
    for pcf in (model.pcf if model is not None else None, pcf_model):
        if pcf is not None:
            d.array(pcf.r).array(pcf.g).value([pcf.density, pcf.count_mean, pcf.count_std, pcf.sigma_m, pcf.n_frames])
        else:
            d.value(None)
    return d.hex()


def file_digest(path: str | Path) -> str:
    """SHA-256 (16 hex digits) of a file's bytes; ``"missing"`` when there is none."""
    p = Path(path)
    if not p.is_file():
        return "missing"
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:16]


def detector_digest(cfg: Config) -> str:
    """The learned detector's checkpoint bytes (the configured one or the shipped default); the
    geometric and oracle detectors have none."""
    if cfg.detection.detector != "learned":
        return cfg.detection.detector
    from socialfg.detection.learned import DEFAULT_CHECKPOINT

    return file_digest(cfg.detection.checkpoint or DEFAULT_CHECKPOINT)


@lru_cache(maxsize=1)
def source_digest() -> str:
    """Every ``.py`` file of the installed package (and ``socialfg.factors``), path and bytes: any
    code change invalidates the cache, committed or not."""
    import socialfg
    import socialfg.factors

    h = hashlib.sha256()
    for pkg in (socialfg, socialfg.factors):
        root = Path(pkg.__file__).resolve().parent
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def run_key(cfg: Config, *, methods: tuple[str, ...], scene: Scene, model: SocialModel | None,
            pcf_model: Any = None) -> str:
    """The cache key of a run (module docstring): equal keys give equal per-robot results."""
    return _key(cfg, scene, methods=list(methods), model=model_digest(model, pcf_model))


def _key(cfg: Config, scene: Scene, **extra: Any) -> str:
    """A digest of the config, the scene's contents, the detector and the code, plus ``extra``."""
    return _Digest().value({"cache_version": CACHE_VERSION, "config": to_dict(cfg), "scene": scene_digest(scene),
                            "detector": detector_digest(cfg), "code": source_digest(), **extra}).hex()


def cached_model(cache_dir: Path | None, cfg: Config, scene: Scene, learn) -> SocialModel:
    """The social model a run learns (``learn()``), stored in ``cache_dir`` under a key of
    everything it depends on (the config without the methods, the scene's contents, the detector,
    the code), so a resumed run does not learn it again. An unreadable file is a miss."""
    from dataclasses import replace

    if cache_dir is None:
        return learn()
    key = _key(replace(cfg, evaluation=replace(cfg.evaluation, methods=())), scene)
    path = Path(cache_dir) / f"model_{key}.npz"
    if path.exists():
        try:
            return SocialModel.load(path)
        except Exception as exc:  # noqa: BLE001 - an unreadable entry is a miss, never a crash
            log.warning("cached model %s is unreadable (%s); learning it again", path, exc)
    model = learn()
    model.save(path)
    return model


def entry_paths(cache_dir: Path, robot: int, key: str) -> tuple[Path, Path]:
    """(rows JSON, perception log npz) of one robot's entry."""
    base = Path(cache_dir) / f"robot_{robot}_{key}"
    return base.with_suffix(".json"), base.with_suffix(".npz")


def _example_path(cache_dir: Path, robot: int, key: str) -> Path:
    return Path(cache_dir) / f"robot_{robot}_{key}.example.pkl"


def load_entry(cache_dir: Path, robot: int, key: str):
    """``(rows, extra, example, PerceptionLog)`` of a stored robot (the order of
    :func:`socialfg.evaluation.runner.evaluate_robot`'s result), or None (a miss). An entry that
    cannot be read is a miss too, with a warning naming the file (it is recomputed and
    overwritten). ``example`` (the frame of the report figure) is None when its file is missing or
    unreadable: the scores do not need it."""
    from socialfg.evaluation.perception import PerceptionLog

    jpath, npath = entry_paths(cache_dir, robot, key)
    if not (jpath.exists() and npath.exists()):
        return None
    try:
        data = json.loads(jpath.read_text())
        rows, extra = data["rows"], data["extra"]
        if not isinstance(rows, list) or not isinstance(extra, dict) or "n_frames" not in extra:
            raise ValueError("unexpected layout")
        plog = PerceptionLog.load(npath)
    except Exception as exc:  # noqa: BLE001 - any unreadable entry is a miss, never a crash
        log.warning("cache entry %s is unreadable (%s: %s); recomputing robot %d", jpath, type(exc).__name__,
                    exc, robot)
        return None
    return rows, extra, _load_example(_example_path(cache_dir, robot, key)), plog


def _load_example(path: Path):
    import pickle

    if not path.exists():
        return None
    try:
        with open(path, "rb") as fh:  # written by store_entry into the run's own cache folder
            return pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - only the report figure needs it
        log.warning("cached report frame %s is unreadable (%s); the report shows another robot", path, exc)
        return None


def store_entry(cache_dir: Path, robot: int, key: str, result: tuple) -> None:
    """Store a robot's result ``(rows, extra, example, PerceptionLog)``: the report frame and the
    perception log first, the JSON (the commit mark) last."""
    import pickle

    from socialfg.atomic import atomic_path
    from socialfg.io.writers import write_json

    rows, extra, example, plog = result
    jpath, npath = entry_paths(cache_dir, robot, key)
    if example is not None:
        with atomic_path(_example_path(cache_dir, robot, key)) as tmp, open(tmp, "wb") as fh:
            pickle.dump(example, fh, protocol=pickle.HIGHEST_PROTOCOL)
    plog.save(npath)
    write_json(jpath, {"rows": rows, "extra": extra})
