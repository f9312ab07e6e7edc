"""The social model, learned from training data only, saved as one object with its provenance.

What is learned (each from the *training* part of a recording, or pooled over several):
tie histograms (paper §Social Ties), the walkable prior, the calibration of q (simulated robots in
the training part: ground truth of the training part only), its imputation gate (simulated robots
in the *validation* part, held out from the calibration; the training part when there is none), and
the PCF baseline's statistics. :func:`learn_model` learns on one scene, :func:`learn_pooled_model` on
several (the default model shipped with the package, :mod:`socialfg.learning.default`).

The calibration and gate are fitted once on Vanilla-MOT's view (methods ``ties`` and ``fg``) and
once more per tracker of ``imputation.calibrate_trackers`` on the same kind of simulated robots
seen through that tracker (``fg_offline``: the offline smoother, which already holds people
Vanilla-MOT misses, so fewer are left to impute): ``SocialModel.tracker_calibrations``.
"""
from __future__ import annotations

import copy
import hashlib
import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from socialfg.config import Config, to_dict
from socialfg.data import eligible_agents, training_part, validation_part
from socialfg.evaluation.kde import occupancy_kde
from socialfg.evaluation.metrics import hidden_people, occupancy_mse
from socialfg.imputation import (
    calibration_samples,
    fit_calibration,
    q_support,
    walkable_map,
    walkable_on_grid,
)
from socialfg.imputation.calibration import recalibrate
from socialfg.imputation.gate import detected_density, fit_gate
from socialfg.imputation.pcf import learn_pcf
from socialfg.pipeline import impute_frame, tie_lookup
from socialfg.simulation import FrameObservation, eval_frames, robot_frames
from socialfg.ties import (
    build_communities,
    dataset_ties,
    learn_tie_model,
    tie_model_from_samples,
)
from socialfg.ties.lookup import TieLookup
from socialfg.types import (
    Calibration,
    Scene,
    SocialModel,
    TieModel,
    Trajectories,
    WalkableMap,
)

log = logging.getLogger(__name__)

Progress = Callable[[str, int], Callable[[int], None]]
GATE_HYPOTHESES = 3  # hypotheses per training frame when fitting the gate (the gain is their mean)
PROVENANCE_VERSION = 1


def _no_progress(stage: str, total: int) -> Callable[[int], None]:
    return lambda n=1: None


def code_version() -> str:
    """The package version, plus the git commit when run from a source checkout."""
    import subprocess
    from importlib.metadata import PackageNotFoundError, version
    from pathlib import Path

    try:
        v = version("socialfg")
    except PackageNotFoundError:
        v = "unknown"
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{v}+{sha}" if sha else v


def config_hash(cfg: Config) -> str:
    """16 hex digits of the SHA-256 of the resolved config (as JSON, sorted keys)."""
    return hashlib.sha256(json.dumps(to_dict(cfg), sort_keys=True, default=str).encode()).hexdigest()[:16]


def _portable(path: str) -> str:
    """A dataset path relative to the source checkout when inside it (no home folders in models)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    try:
        return str(Path(path).resolve().relative_to(root))
    except ValueError:
        return Path(path).name


def provenance(scenes: Sequence[Scene], *, cfg: Config, parts: Sequence[str]) -> dict[str, Any]:
    """Where a model comes from: datasets (name, path), the split used, config hash, code version."""
    return {"version": PROVENANCE_VERSION,
            "datasets": [{"name": s.name, "path": _portable(s.path), "format": s.format} for s in scenes],
            "split": {"part": "train", "train_fraction": cfg.data.train_fraction,
                      "validation_fraction": cfg.data.validation_fraction},
            "learned": list(parts), "config_hash": config_hash(cfg), "seed": cfg.seed,
            "code_version": code_version()}


def default_calibration(cfg: Config) -> Calibration:
    """The uncalibrated q (the paper's) with the config's target."""
    return Calibration(label_radius_m=cfg.imputation.calibration_label_radius_m,
                       target=cfg.imputation.calibration_target, kernel_sigma_m=cfg.evaluation.kernel_sigma_m)


@dataclass
class _CalibrationData:
    """Calibration samples and the kept frames for the gate, from simulated training robots."""

    feats: list
    labels: list
    frames: list[tuple[int, FrameObservation]]
    rng: np.random.Generator | None = None  # what the gate's fit draws from (after the samples')
    walks: list = None  # the walkable prior of each kept frame (None = the model's)

    def extend(self, other: "_CalibrationData") -> None:
        """Append ``other``'s samples, frames and walkable priors (pooling scenes); ``rng`` stays."""
        self.feats += other.feats
        self.labels += other.labels
        self.frames += other.frames
        self.walks += other.walks


#: The tracker views in the order of their random streams (:func:`_view_streams`): fixed, so that
#: calibrating one more view leaves every other view's draws as they were; a new view goes last.
VIEW_STREAMS = ("fg_offline", "fg")


def _view_streams(rng: np.random.Generator) -> dict[str, np.random.Generator]:
    """One child of ``rng`` per tracker view of :data:`VIEW_STREAMS`, keyed by its name (not by its
    place in ``imputation.calibrate_trackers``)."""
    return dict(zip(VIEW_STREAMS, rng.spawn(len(VIEW_STREAMS))))


def _robot_observations(train: Trajectories, scene: Scene, robot_id: int, frames, ties: TieModel, *, cfg: Config,
                        rng: np.random.Generator, trackers: Sequence[str]):
    """One simulated robot's frames as the robot believes them: Vanilla-MOT's view in
    ``detections``, ``history`` and the tie classes, and, per name of ``trackers`` (``"fg"``: the
    online factor-graph tracker; ``"fg_offline"``: the offline smoother over every scan of the run),
    that tracker's beliefs in ``beliefs`` (:func:`socialfg.pipeline.frame.with_belief`). One
    simulation feeds every view, so each tracker's calibration sees the same robots and scans."""
    if not trackers:
        return robot_frames(train, scene.obstacles, robot_id, cfg=cfg, rng=rng, frame_filter=frames)
    from socialfg.evaluation.perception import perceived_run
    from socialfg.graph.build import TieSurfaces

    obs, _, _, _ = perceived_run(train, scene.obstacles, robot_id, frames, TieSurfaces.from_model(ties), cfg=cfg,
                                 rng=rng, fg="fg" in trackers, offline="fg_offline" in trackers)
    return obs


def _calibration_data(train: Trajectories, scene: Scene, ties: TieModel, walk: WalkableMap | None, *,
                      cfg: Config, rng: np.random.Generator, progress: Progress, robot_offset: int = 0,
                      trackers: Sequence[str] = ()) -> dict[str | None, _CalibrationData]:
    """Simulate robots in the training split and collect q's features against the hidden people
    (the people the robot's beliefs miss), per view: ``None`` for Vanilla-MOT's, and one per name
    of ``trackers`` (:func:`_robot_observations`, one simulation for every view).

    Vanilla-MOT's view draws from ``rng`` exactly as when it is the only view; each tracker's
    feature subsampling (and the gate's fit after it) draws from its own child of ``rng``.
    ``robot_offset`` keeps robot ids of different scenes apart (the gate's bound is over robots).
    """
    from socialfg.pipeline.frame import with_belief

    r_pick, r_sim, r_sub = rng.spawn(3)
    streams = _view_streams(rng)
    subs = {None: r_sub, **{t: streams[t] for t in trackers}}
    out = {view: _CalibrationData([], [], [], r, []) for view, r in subs.items()}
    elig = eligible_agents(train, min_duration_s=cfg.evaluation.min_robot_duration_s)
    if len(elig) == 0:
        return out
    radius = cfg.imputation.calibration_label_radius_m
    robots = r_pick.choice(elig, size=min(cfg.imputation.calibration_robots, len(elig)), replace=False)
    lookup = tie_lookup(ties, cfg)
    frame_lists = [eval_frames(train, int(rid), cfg=cfg)[: cfg.imputation.calibration_frames] for rid in robots]
    advance = progress("calibration", int(sum(len(f) for f in frame_lists)))
    for rid, frames, r in zip(robots, frame_lists, r_sim.spawn(len(robots))):
        for seen in _robot_observations(train, scene, int(rid), frames, ties, cfg=cfg, rng=r, trackers=trackers):
            wmask = walkable_on_grid(walk, seen.blind.grid) if walk is not None else None
            for view, into in out.items():
                obs = seen if view is None else with_belief(seen, view)
                det = obs.detections
                comm = build_communities(det.pos, det.vel, obs.strong, obs.blind.grid, cfg=cfg.communities,
                                         cells=q_support(obs.blind, wmask, cfg.imputation))
                hidden = hidden_people(obs.gt_pos, det.pos, radius_m=cfg.evaluation.match_radius_m)
                f, lab = calibration_samples(det, comm, obs.blind, lookup, obs.gt_pos[hidden],
                                             robot_pos=obs.robot_pos, cfg=cfg.imputation, walkable=wmask,
                                             label_radius_m=radius, rng=into.rng,
                                             target=cfg.imputation.calibration_target,
                                             kernel_sigma_m=cfg.evaluation.kernel_sigma_m,
                                             context=cfg.imputation.context_features)
                into.feats.append(f)
                into.labels.append(lab)
                into.frames.append((robot_offset + int(rid), replace(obs, scan=None, history=[],
                                                                     raw_detections=None, beliefs={})))
                into.walks.append(walk)
            advance(1)
    return out


def _fit(data: _CalibrationData, ties: TieModel, walk: WalkableMap | None, *, cfg: Config,
         rng: np.random.Generator, held_out: _CalibrationData | None = None) -> Calibration:
    """The logistic map of q on the training frames (with ``imputation.recalibrate``, its logit's
    scale and offset re-fitted on ``held_out``), then the imputation gate on ``held_out``'s frames
    (simulated robots of the validation part) or, without any, on the same training frames.

    Why held out: the gate's question is whether the fitted q gains on frames it was not fitted on,
    and later in the recording (crowd density is not stationary over a run). Fitted on the
    calibration's own frames it opened on bo-360-090 and then lost 5 % on the test robots.
    """
    if not data.feats:
        return default_calibration(cfg)
    calib = fit_calibration(np.concatenate(data.feats, axis=0), np.concatenate(data.labels),
                            label_radius_m=cfg.imputation.calibration_label_radius_m,
                            target=cfg.imputation.calibration_target, kernel_sigma_m=cfg.evaluation.kernel_sigma_m)
    gate_data = held_out if held_out is not None and held_out.frames else data
    if cfg.imputation.recalibrate and gate_data is not data and gate_data.feats:
        calib = recalibrate(calib, np.concatenate(gate_data.feats, axis=0), np.concatenate(gate_data.labels))
    return fit_training_gate(gate_data.frames, SocialModel(ties, calib, walk), tie_lookup(ties, cfg), cfg=cfg,
                             rng=rng, walks=gate_data.walks)


def fit_training_gate(frames: list[tuple[int, FrameObservation]], model: SocialModel, lookup: TieLookup, *,
                      cfg: Config, rng: np.random.Generator, walks: list | None = None) -> Calibration:
    """``model.calibration`` with the gate's density threshold fitted from the MSE gain of imputing on
    ``frames`` (imputation.gate) and, with ``imputation.fit_draw_min_q``, Alg. 1's draw floor chosen with it.

    ``frames`` are (simulated robot, frame) pairs: the robot is the unit of the confidence bound;
    ``walks`` the walkable prior of each frame (default: the model's).

    The floor (beyond the paper, docs/choices.md): with ``fit_draw_min_q`` the gate is fitted once
    with the configured ``draw_min_q`` and once with the paper's draw (floor 0) on the same frames and
    the same draws, and the floor whose gate gains most in total on these frames is the model's
    (``Calibration.draw_min_q``); a tie keeps the configured one. Why: a pooled model's q is less
    confident on a recording it did not learn, few cells clear the configured floor there, and its
    gain shrinks; the model's own validation robots say which draw pays for it.
    """
    sigma = cfg.evaluation.kernel_sigma_m
    icfg = replace(cfg, imputation=replace(cfg.imputation, hypotheses=GATE_HYPOTHESES))
    walks = walks if walks else [model.walkable] * len(frames)
    rngs = rng.spawn(len(frames) + 1)  # one per frame, the last for the gate's sign flips
    robots = np.asarray([rid for rid, _ in frames])
    dens = np.asarray([detected_density(obs.detections.pos, obs.robot_pos, r_nav_m=cfg.imputation.r_nav_m)
                       for _, obs in frames])
    strata = robots // ROBOT_ID_STRIDE if cfg.imputation.gate_per_source else None
    # what no floor changes, once per frame: the true occupancy and the detections' own MSE
    truth = [occupancy_kde(obs.gt_pos, obs.blind.grid, sigma_m=sigma) for _, obs in frames]
    mse0 = [occupancy_mse(pi, occupancy_kde(obs.detections.pos, obs.blind.grid, sigma_m=sigma))
            for pi, (_, obs) in zip(truth, frames)]
    fitting = cfg.imputation.fit_draw_min_q and cfg.imputation.draw_min_q > 0.0
    floors = [cfg.imputation.draw_min_q, 0.0] if fitting else [None]  # None: the config's, as without the fit
    best: tuple[float, float, float | None] | None = None  # (total gain above the gate, gate, floor)
    for floor in floors:
        # the same draws for every floor (common random numbers): the choice sees the floor, not the draw
        frame_rngs = [copy.deepcopy(r) for r in rngs] if fitting else rngs
        calib = replace(model.calibration, draw_min_q=floor)
        gain = np.empty(len(frames))
        for i, ((_, obs), pi, r, walk) in enumerate(zip(frames, truth, frame_rngs, walks)):
            m = replace(model, calibration=calib, walkable=walk)
            _, _, hyps = impute_frame(obs, m, lookup, cfg=icfg, rng=r, gate=False)
            mse1 = np.mean([occupancy_mse(pi, occupancy_kde(np.concatenate([obs.detections.pos, h.pos]),
                                                             obs.blind.grid, sigma_m=sigma)) for h in hyps])
            gain[i] = mse0[i] - mse1
        gate = fit_gate(dens, gain, robots, rng=frame_rngs[-1], strata=strata)
        total = float(gain[dens >= gate].sum()) if np.isfinite(gate) else -math.inf
        if best is None or total > best[0]:
            best = (total, gate, floor)
    _, gate, floor = best
    return replace(model.calibration, gate_min_density=gate, draw_min_q=floor if np.isfinite(gate) else None)


def for_methods(cfg: Config, methods: Sequence[str]) -> Config:
    """``cfg`` learning only the tracker calibrations that ``methods`` use (a tracker's method is
    named after it: ``fg``, ``fg_offline``): a run without ``fg_offline`` need not simulate robots
    through the smoother."""
    keep = tuple(t for t in cfg.imputation.calibrate_trackers if t in methods)
    if keep == cfg.imputation.calibrate_trackers:
        return cfg
    return replace(cfg, imputation=replace(cfg.imputation, calibrate_trackers=keep))


def _scene_walkable(train: Trajectories, scene: Scene, cfg: Config) -> WalkableMap | None:
    """The walkable prior of ``scene`` from its training part ``train`` (None when
    ``imputation.use_walkable`` is off)."""
    if not cfg.imputation.use_walkable:
        return None
    return walkable_map(train.pos, dilate_m=cfg.imputation.walkable_dilate_m, obstacles=scene.obstacles)


def learn_model(train: Trajectories, scene: Scene, *, cfg: Config, rng: np.random.Generator,
                progress: Progress = _no_progress, pcf: bool = False,
                validation: Trajectories | None = None) -> SocialModel:
    """Tie histograms, walkable prior, calibration and gate (and, with ``pcf``, the PCF baseline's
    target) from the training split ``train`` of ``scene`` only; with a non-empty ``validation``
    part (:func:`socialfg.data.validation_part`) the gate is fitted on simulated robots there."""
    ties = learn_tie_model(train, cfg=cfg.ties)
    walk = _scene_walkable(train, scene, cfg)
    held_out = validation is not None and len(validation) > 0
    calib = default_calibration(cfg)
    trackers: dict[str, Calibration] = {}
    if cfg.imputation.calibrate:
        r_cal, r_val = rng.spawn(2) if held_out else (rng, None)
        fits = _scene_fit(train, validation, scene, ties, walk, cfg=cfg, r_cal=r_cal, r_val=r_val, progress=progress)
        calib = fits.pop(None)
        trackers = fits
    pcf_model = _learn_pcf(train, scene, cfg) if pcf else None
    parts = ["ties", "walkable" if walk is not None else "", "calibration" if cfg.imputation.calibrate else "",
             "gate on validation" if cfg.imputation.calibrate and held_out else "",
             *(f"calibration for {name}" for name in trackers), "pcf" if pcf else ""]
    return SocialModel(ties, calib, walk, pcf=pcf_model,
                       provenance=provenance([scene], cfg=cfg, parts=[p for p in parts if p]),
                       tracker_calibrations=trackers)


def _scene_fit(train: Trajectories, validation: Trajectories | None, scene: Scene, ties: TieModel,
               walk: WalkableMap | None, *, cfg: Config, r_cal: np.random.Generator, r_val: np.random.Generator | None,
               progress: Progress) -> dict[str | None, Calibration]:
    """q's calibration on simulated robots of ``train``, recalibrated and gated on robots of
    ``validation`` (drawn from ``r_val``; None: no held-out part): per view, ``None`` for
    Vanilla-MOT's and each tracker of ``imputation.calibrate_trackers`` (:func:`_calibration_data`)."""
    views = cfg.imputation.calibrate_trackers
    data = _calibration_data(train, scene, ties, walk, cfg=cfg, rng=r_cal, progress=progress, trackers=views)
    held = (_calibration_data(validation, scene, ties, walk, cfg=cfg, rng=r_val, progress=progress, trackers=views)
            if r_val is not None else {})
    return {view: _fit(d, ties, walk, cfg=cfg, rng=d.rng, held_out=held.get(view)) for view, d in data.items()}


def _learn_pcf(train: Trajectories, scene: Scene, cfg: Config):
    return learn_pcf(train, cfg=cfg.pcf, cells_per_m=cfg.sensing.cells_per_m,
                     walkable_dilate_m=cfg.imputation.walkable_dilate_m, obstacles=scene.obstacles)


ROBOT_ID_STRIDE = 10_000_000  # robot ids of different scenes never collide in the pooled gate


def learn_pooled_model(scenes: Sequence[Scene], *, cfg: Config, rng: np.random.Generator,
                       progress: Progress = _no_progress) -> SocialModel:
    """One social model from the training splits of several recordings (the shipped default).

    Choice: tie samples of every recording are pooled before the histograms (a recording with more
    pairs weighs more); the calibration is fitted on the pooled simulated training robots of every
    recording and the gate on their pooled validation robots, each with its own scene's walkable prior; the model itself carries no
    walkable prior (a map of one scene's frame, meaningless for another recording: a recording
    brings its own, :func:`socialfg.pipeline.recording.recording_walkable`) and no PCF target
    (the PCF baseline needs the target scene's density).
    """
    if not scenes:
        raise ValueError("learn_pooled_model: no scenes")
    trains = [training_part(s.trajectories, cfg.data) for s in scenes]
    vals = [validation_part(s.trajectories, cfg.data) for s in scenes]
    samples = [dataset_ties(tr, cfg=cfg.ties) for tr in trains]
    delta, strong, directed = (np.concatenate(arrays) for arrays in zip(*samples))
    ties = tie_model_from_samples(delta, strong, cfg=cfg.ties, directed=directed)
    calib = default_calibration(cfg)
    r_cal, r_gate = rng.spawn(2)
    trackers: dict[str, Calibration] = {}
    if cfg.imputation.calibrate:
        fits = _pooled_fit(scenes, trains, vals, ties, cfg=cfg, rng=r_cal, gate_rng=r_gate, progress=progress)
        calib = fits.pop(None)
        trackers = fits
    parts = ["ties", "calibration"] if cfg.imputation.calibrate else ["ties"]
    if cfg.imputation.calibrate and any(len(v) for v in vals):
        parts.append("gate on validation")
    parts += [f"calibration for {name}" for name in trackers]
    return SocialModel(ties, calib, None, provenance=provenance(scenes, cfg=cfg, parts=parts),
                       tracker_calibrations=trackers)


def _pooled_fit(scenes: Sequence[Scene], trains: Sequence[Trajectories], vals: Sequence[Trajectories], ties: TieModel,
                *, cfg: Config, rng: np.random.Generator, gate_rng: np.random.Generator,
                progress: Progress) -> dict[str | None, Calibration]:
    """q's calibration fitted on the pooled simulated training robots of every scene, the gate on
    their pooled validation robots (each frame with its own scene's walkable prior), per view:
    ``None`` for Vanilla-MOT's and each tracker of ``imputation.calibrate_trackers``
    (:func:`_calibration_data`, one simulation for every view). Vanilla-MOT's gate draws from
    ``gate_rng``, each tracker's from its own child of it."""
    views = (None, *cfg.imputation.calibrate_trackers)
    data = {v: _CalibrationData([], [], [], None, []) for v in views}
    held = {v: _CalibrationData([], [], [], None, []) for v in views}
    for i, (scene, train, val, r) in enumerate(zip(scenes, trains, vals, rng.spawn(len(scenes)))):
        walk = _scene_walkable(train, scene, cfg)
        r_train, r_val = r.spawn(2) if len(val) else (r, None)
        parts_ = [(data, train, r_train)] + ([(held, val, r_val)] if r_val is not None else [])
        for into, part, rp in parts_:
            per_view = _calibration_data(part, scene, ties, walk, cfg=cfg, rng=rp, progress=progress,
                                         robot_offset=i * ROBOT_ID_STRIDE, trackers=views[1:])
            for view, d in per_view.items():
                into[view].extend(d)
    fits = {None: _fit(data[None], ties, None, cfg=cfg, rng=gate_rng, held_out=held[None])}
    # spawned after Vanilla-MOT's fit has drawn its children, so that its draws stay as with no tracker
    streams = _view_streams(gate_rng)
    for v in views[1:]:
        fits[v] = _fit(data[v], ties, None, cfg=cfg, rng=streams[v], held_out=held[v])
    return fits


def with_scene_walkable(model: SocialModel, scene: Scene, *, cfg: Config) -> SocialModel:
    """``model`` with ``scene``'s own walkable prior, learned from its training part: how a pooled
    model (which carries none, :func:`learn_pooled_model`) is evaluated on a bundled recording.
    Unchanged when ``imputation.use_walkable`` is off."""
    walk = _scene_walkable(training_part(scene.trajectories, cfg.data), scene, cfg)
    return model if walk is None else replace(model, walkable=walk)
