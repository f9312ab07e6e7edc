"""Configuration: one frozen dataclass tree whose defaults are the paper's values.

Units are in field names; degrees appear only here (``_deg``) and are converted by the stage that
uses them. ``load_config(path, overrides)`` reads ``configs/*.toml`` with :mod:`tomllib` and
rejects unknown keys (naming the nearest valid one), wrong types, non-finite and out-of-range values
and contradictory pairs (:func:`check_config`), each with a one-line :class:`ConfigError`. The rules
are tables (``_CHOICES``, ``_POSITIVE``, ``_UNIT_INTERVAL``, ..., ``_ORDERED``) below the dataclasses.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, NamedTuple, get_type_hints

from socialfg.errors import ConfigError


@dataclass(frozen=True)
class DataConfig:
    train_fraction: float = 0.7  # paper: 70:30 temporal split
    # the last part of the training range held out (protocol_split): train = [0, train - validation),
    # validation = [train - validation, train) (the gate's fit, tuning), test = [train, 1]; 0 = none
    validation_fraction: float = 0.15
    resample_hz: float = 0.0  # 0 = keep the file's rate
    sdd_labels: tuple[str, ...] = ("Pedestrian",)


@dataclass(frozen=True)
class SensingConfig:
    n_rays: int = 720  # paper: 360 deg at 0.5 deg
    fov_deg: float = 360.0
    range_min_m: float = 0.05
    range_max_m: float = 8.0
    body_model: str = "legs"  # "legs" (two leg circles) or "body" (one circle)
    leg_radius_m: float = 0.06
    leg_separation_m: float = 0.25  # centre to centre, across the heading
    gait_swing_m: float = 0.15  # peak fore-aft leg offset at walking speed
    gait_step_hz_per_mps: float = 1.4  # leg swing frequency per m/s of speed
    body_radius_m: float = 0.2
    range_noise_std_m: float = 0.01  # a real 2-D LiDAR: ~1 cm; the learned detector is trained with it
    dropout_prob: float = 0.01
    heading_smoothing_s: float = 0.5  # velocity smoothing window for the robot's heading
    still_speed_mps: float = 0.1  # below this the heading is held
    cells_per_m: float = 8.0  # paper: 8 cells/m
    window_half_m: float = 8.0  # local window = square of side 2 * this, centred on the robot
    # Realism (sensing/clutter.py, sensing/lidar.py); every default is off and leaves scans and the
    # noise stream bit-identical to the paper's simulator. configs/realistic.toml turns them on.
    clutter_per_100m2: float = 0.0  # static clutter objects per 100 m^2 of free floor (0 = none)
    clutter_clearance_m: float = 0.5  # no clutter within this of any recorded trajectory point
    range_noise_per_m: float = 0.0  # noise std = range_noise_std_m + this * range
    mixed_pixel_prob: float = 0.0  # chance that the background ray at a depth edge returns in between
    grazing_dropout_deg: float = 90.0  # returns drop out more and more beyond this incidence (>= 90 = off)
    range_resolution_m: float = 0.0  # readings rounded to this step, as a driver's 1 mm (0 = exact)
    drop_out_of_range: bool = False  # noisy reading outside [range_min_m, range_max_m] = no return, as a driver


@dataclass(frozen=True)
class DetectionConfig:
    detector: str = "learned"  # "learned" (DR-SPAAM-style), "geometric", "oracle" (reads ground truth)
    min_visible_rays: int = 3  # a person is "visible" (detectable) when hit by this many rays
    pos_noise_std_m: float = 0.05  # oracle only
    vel_noise_std_mps: float = 0.1  # oracle only
    nms_radius_m: float = 0.5  # non-maximum suppression of the geometric detector (issue: 0.5 m)
    score_threshold: float = 0.5  # detections below this score are dropped before tracking
    # geometric: range-jump segmentation, circle fitting, leg pairing
    jump_base_m: float = 0.1  # segment break when |r_i - r_{i+1}| > jump_base_m + jump_rel * r
    jump_rel: float = 0.03
    min_segment_points: int = 2
    max_leg_radius_m: float = 0.15
    leg_pair_max_m: float = 0.55  # two legs closer than this form one person
    # learned: DR-SPAAM-style cutouts and 1-D CNN (torch, lazily imported)
    checkpoint: str = ""  # "" = the checkpoint shipped in socialfg/detection/checkpoints/
    cutout_window_m: float = 1.0
    cutout_points: int = 48
    cutout_depth_m: float = 1.0
    use_memory: bool = False  # spatial-attention memory over past scans (DR-SPAAM)
    memory_alpha: float = 0.5
    # smooth --bag of a stationary scanner (no pose source: the rays of consecutive scans align, as the
    # memory assumes; it has no ego-motion compensation): memory on at this alpha (0 = leave use_memory).
    # Chosen on the training bags positive_3 / positive_6 (table_real_scans.py --sweep-memory) by mean(recall - others / 10) at
    # score_threshold 0.5 over alpha 0.1 / 0.2 / 0.3 / 0.5 / off: 0.742 / 0.760 / 0.773 / 0.769 / 0.740.
    stationary_memory_alpha: float = 0.3
    vote_radius_m: float = 0.2  # learned: votes gathered within this radius (0.3: AP@0.5 0.81)
    learned_nms_radius_m: float = 0.3  # learned: NMS radius (0.5 m merges neighbours in dense crowds)
    learned_support_votes: float = 3.0  # learned: score *= 1 - exp(-votes / this) (0 = mean probability)
    # train-detector
    train_scans: int = 4000
    train_epochs: int = 8
    train_batch: int = 1024
    train_lr: float = 1e-3
    train_noise_std_m: float = 0.01
    train_dropout_prob: float = 0.01
    # Near-range people (train-detector): this share of the training robots follow their pedestrian (who stays in
    # the crowd) lagging train_follow_lag_s behind on the same path, so that person walks 0.3-1.5 m in front of
    # the sensor (a robot replacing a pedestrian rarely sees anybody that close; a still scanner beside a
    # walkway does). 0 = off (drspaam_small.pt); configs/detector_real.toml sets it for drspaam_real.pt.
    train_follow_fraction: float = 0.0
    train_follow_lag_min_s: float = 0.3  # s, each follower's lag is drawn uniformly between these two
    train_follow_lag_max_s: float = 1.0


@dataclass(frozen=True)
class TrackingConfig:
    motion_model: str = "ca"  # constant acceleration (the paper's tracker)
    accel_noise_std: float = 0.2  # sqrt of the spectral density: jerk (CA, m/s^3) or acceleration (CV)
    meas_noise_std_m: float = 0.15  # tuned on HERMES training robots with the learned detector
    gate: str = "mahalanobis"  # "mahalanobis" (chi-square) or "distance"
    gate_chi2: float = 9.21  # 99 % for 2 dof
    gate_distance_m: float = 0.8
    birth_hits: int = 2  # confirmed after this many hits
    birth_window: int = 5  # ... within this many frames
    max_coast_s: float = 1.5  # delete after this long unassigned
    max_coast_in_view_s: float = 0.5  # ... or this long while it should be visible
    init_vel_std_mps: float = 1.0
    confirm_motion_m: float = 0.0  # a track is confirmed only once it moved this far from its birth (0 = hits only)


@dataclass(frozen=True)
class BackgroundConfig:
    """Static-return map of recorded scans (detection.background): what does not move for a long
    time is not a walking person. Off by default on simulated robots (their scenes have no clutter)."""

    enabled: bool = False  # reject detections on static returns (smooth --bag turns it on with --background)
    cell_m: float = 0.1  # m, cell side of the static-return map (world frame; laser frame when no pose)
    min_observed: int = 20  # scans that must have seen a cell before it can be called static
    static_ratio: float = 0.5  # a cell is static when hit in at least this fraction of the scans that saw it
    radius_m: float = 0.3  # m, a detection is background when a static cell lies within this of its centre
    # (0.2 -> 0.3 on the training bags positive_3 / positive_6: other detections 1.66 -> 1.00, 0.55 -> 0.37
    # per scan, person recall -0.005; furniture detections sit between two legs or behind one)
    support_m: float = 0.2  # m, with a scan given: a detection's own returns are the scan's returns within this
    # of its centre; 0 = the centre rule alone (radius_m). Choice: 2026-12-22, see support_static_fraction
    support_static_fraction: float = 0.7  # background when at least this share of its own returns hit static cells
    # (a person beside a chair has returns in free space, the chair's in static cells). Chosen on the training bags
    # positive_3 / positive_6 by mean(recall - others/10) at threshold 0.5 (table_real_scans.py --sweep-background):
    # centre rule 0.766; support 0.2 m with 0.5 / 0.7 / 0.9 of returns 0.774 / 0.776 / 0.776; 0.15 and 0.25 m at 0.7
    # 0.776 (0.25 m at 0.5: 0.771); see docs/tuning.md
    confirm_motion_m: float = 0.3  # with the map on, Vanilla-MOT also confirms a track only once it moved this far
    offline: bool = True  # a whole recording: the map from every scan (hindsight); false = only past scans
    no_return_free_m: float = 8.0  # m, a ray without a return counts as seeing free space out to this (0 = sees nothing)
    weak_detections: bool = False  # with the map on, the offline smoother is still fed weak detections (offline.weak_score)
    # (training bags, mean recall - others/10 of fg_offline: 0.770 without, 0.751 with weak_score 0.1: real clutter
    # scores in the weak band beside the person)


@dataclass(frozen=True)
class TiesConfig:
    t_c_s: float = 1.0  # paper
    r_max_m: float = 5.0  # paper
    eps_l_m: float = 0.5  # paper
    eps_theta_deg: float = 45.0  # paper
    r_bin_m: float = 0.25  # paper: 25 cm
    theta_bin_deg: float = 10.0  # paper: 10 deg
    padding: float = 1.0  # paper: constant padding p = 1 outside the disk
    smoothing_bins: float = 1.0  # Gaussian smoothing of the histograms, in bins (0 = none)
    min_presence: float = 0.8  # fraction of the t_c window both agents must be observed
    still_speed_mps: float = 0.1  # heading held below this speed


@dataclass(frozen=True)
class CommunityConfig:
    alpha: float = 0.2  # paper Eq. mahalanobis
    beta: float = 0.1  # paper Eq. mahalanobis
    knn_k: int = 3


@dataclass(frozen=True)
class ImputationConfig:
    eps_s: float = 0.5  # paper: 50 %
    r_s_m: float = 2.0  # paper
    draw_min_q: float = 0.5  # cells with q at or below it are not drawn (chosen on validation, docs/tuning.md); 0 = the paper
    # choose per model, with its gate on its validation robots, between draw_min_q and the paper's 0 (docs/choices.md)
    fit_draw_min_q: bool = False
    r_nav_m: float = 8.0  # paper silent; choice: the LiDAR range (the whole sensed neighbourhood)
    hypotheses: int = 10
    max_virtual: int = 40
    sensor_sigma_m: float = 0.1  # Gaussian sensor model for the pre-filtered maps
    min_separation_m: float = 0.35  # no two agents closer than this (body exclusion)
    use_walkable: bool = True
    tie_evidence: bool = True  # false = ablation: q from the calibrated prior of unseen walkable cells only
    walkable_dilate_m: float = 0.0  # walkable prior: training positions dilated by this (chosen on validation, docs/tuning.md)
    calibrate: bool = True
    calibration_robots: int = 6
    calibration_frames: int = 40
    calibration_target: str = "kernel"  # q = expected hidden occupancy (kernel) or P(person in disk)
    calibration_label_radius_m: float = 0.5  # "disk" target radius (= evaluation.match_radius_m)
    claim: bool = True  # a virtual agent accounts for the hidden occupancy it explains
    gate: bool = True  # impute only where the training split says it pays (imputation.gate); false = paper
    fast_kernel: bool = True  # Alg. 1's loop compiled with numba (issue 12); false = the numpy loop (reference)
    gate_per_source: bool = True  # pooled models: no source recording may lose where the gate opens (issue 11)
    context_features: bool = True  # calibrate q on the tie product plus the cell's context; false = tie product only
    # with context_features, also the scan's shadow at the cell (socialfg.imputation.shadow): what the
    # ray's return is (a believed person or not) and how deep behind it the cell lies; "all" of its
    # features, only the "near" depth bins (within 1 m of the return), or "off"
    shadow_features: str = "off"
    # re-fit the scale and offset of q's logit on the validation part's simulated robots (later in
    # time than the training part: crowd density drifts over a run); false = the training fit as is
    recalibrate: bool = True
    # trackers whose method gets q fitted on that tracker's own beliefs (calibration, recalibration and gate on
    # simulated robots fed through it): a tracker that holds hidden people leaves fewer to impute; () = none,
    # every method uses the calibration on Vanilla-MOT's view (docs/tuning.md)
    calibrate_trackers: tuple[str, ...] = ("fg_offline",)


@dataclass(frozen=True)
class EvaluationConfig:
    kernel_sigma_m: float = 0.5  # paper
    match_radius_m: float = 0.5
    robots: int = 5
    max_frames: int = 0  # 0 = all
    eval_period_s: float = 0.4  # evaluate one frame every this many seconds
    min_robot_duration_s: float = 4.0
    methods: tuple[str, ...] = ("vanilla", "ties")
    split: str = "test"  # the part robots are evaluated on: "test" (for the tables) or "validation" (for tuning)


@dataclass(frozen=True)
class PcfConfig:
    """The PCF baseline (Oztireli & Gross 2012; paper Baselines): estimator, target and synthesis."""

    sigma_m: float = 0.25  # Gaussian kernel of the PCF estimator (issue 5)
    r_min_m: float = 0.2  # PCF radii r_min .. r_max in r_step steps (issue 5)
    r_max_m: float = 5.0
    r_step_m: float = 0.1
    tolerance: float = 0.04  # a candidate is kept while the PCF stays this close to the target
    relax_factor: float = 1.5  # tolerance *= this after max_failures rejected candidates in a row
    max_failures: int = 50
    max_darts: int = 5000  # total candidates per hypothesis
    refine_steps: int = 0  # optional gradient refinement steps after synthesis (0 = off)
    train_frame_stride: int = 10  # target PCF: mean over every this-many training frames


GRAPH_ROBUST_CHOICES = ("huber", "cauchy", "none")


@dataclass(frozen=True)
class GraphConfig:
    window_s: float = 1.0  # sliding window over the last T frames (issue: about 1 s)
    detection_sigma_m: float = 0.15  # isotropic position noise of one detection (= tracking.meas_noise_std_m)
    robust: str = "huber"  # m-estimator on detections: "huber", "cauchy" or "none" (plain Gaussian, ablation)
    robust_k: float = 1.345  # m-estimator threshold in sigmas (Huber 95 % efficiency; Cauchy's is 2.3849)
    motion_qc: float = 0.02  # WNOA PSD of the acceleration, m^2/s^3 per axis (fg tracker IDF1, 3 uo-180 robots: 0.579 at 0.02, 0.560 at 0.04, 0.572 at 0.01)
    tie_floor_sigma_m: float = 2.0  # broad Gaussian floor under the tie factor, metres
    lm_max_iter: int = 3  # LM outer iterations (fg on uo-180, H=10: MSE 0.0193 at 5, 0.0191 at 3, 0.0203 at 2)
    lm_lambda0: float = 1e-3  # initial damping
    lm_tol: float = 1e-3  # stop when the relative error decrease falls below this
    smooth_tracks: bool = False  # fg: smooth tracks over the window first (measured worse: uo-180 0.0200 vs 0.0192)
    tracker_max_coast_s: float = 3.0  # fg tracker: a coasting track lives this long while unseen (Vanilla-MOT 1.5)
    tracker_neighbours: int = 3  # fg tracker: tie factors per coasting track
    tracker_tie_sigma: float = 1.0  # fg tracker: temperature of its tie factors
    tracker_ties: bool = True  # fg tracker: false = motion and detections only (ablation)
    fg_tracker: bool = True  # method fg: the factor-graph tracker's tracks; false = Vanilla-MOT's (ablation)
    refine: bool = True  # method fg: re-optimise each hypothesis in its graph; false = Alg. 1's samples (ablation)
    refine_walkable: bool = True  # the refinement's occlusion factor pulls into unseen *walkable* cells; false = unseen only
    backend: str = "batched"  # "batched": graphs linearised in numpy (fast); "gtsam": CustomFactors + GTSAM (reference)

    def __post_init__(self) -> None:
        # GraphConfig is built directly in code (tests, benches): check it on construction, by the
        # same table as a loaded config (every number > 0, see _POSITIVE)
        _check_section(self, "graph.")


@dataclass(frozen=True)
class OfflineConfig:
    """Settings of the offline smoother.

    Tuned values were chosen on HERMES *training-split* robots only (``experiments/dev_offline.py
    score --split train``: 3 robots x <= 200 frames each of uo-180, uo-300 and bo-360-090); the
    bracket gives the mean IDF1 gain over the online fg tracker, in points, of the alternatives
    (final defaults: +7.3), measured at the final settings unless marked with the tuning stage's
    base. Untuned values say why they were picked.
    """

    # 1. tracklets
    tracklet_qc: float = 0.02  # m^2/s^3, CV process noise, = graph.motion_qc (first design: 0.5 was 4 points worse)
    tracklet_sigma_m: float = 0.2  # m, the gate's detection noise (0.1: -2.8, 0.15: -0.7, 0.25: -1.3; coast 2 s base)
    tracklet_gate_chi2: float = 9.21  # 2 dof, 99 % (6: -3.5 at sigma 0.1; 13.8: -0.2 at sigma 0.15)
    tracklet_max_miss_s: float = 0.3  # s, first pass: short, pure tracklets to measure the flow from (not tuned)
    tracklet_max_in_view_s: float = 0.5  # s, ends after this long predicted in seen-free space (0.25: -1.0, 1: -0.2)
    init_vel_std_mps: float = 1.0  # m/s, velocity std of a new tracklet (a walking speed; not tuned)
    merge_radius_m: float = 0.2  # m, two live tracklets both seen lately and predicted this close are one person
    # (smoother_tracklets.merge_duplicates; 0 = off: -3.5; at speed 0.5, against 0.2: 0: -2.8, 0.12: -1.4, 0.16: -0.5,
    # 0.25: -1.1, 0.35: -7.8)
    merge_speed_mps: float = 1.0  # m/s, ... whose velocities differ by less than this (0.3: -1.6, 0.5: -0.8, 2: +0.2,
    # none: +0.2, within noise; 1 keeps a walker passing a post apart)
    weak_score: float = 1.0  # detections scoring in [weak_score, detection.score_threshold) may extend a tracklet,
    # never start one (pipeline.smoother_tracklets.extend_with_weak); at or above the threshold: none
    flow_passes: int = 2  # passes after the first, coasting with the previous pass's flow (0: -6.8; 1: -0.4 at sigma 0.1)
    flow_max_miss_s: float = 2.0  # s, max_miss of those passes (3: -0.45 at sigma 0.15)
    # crowd flow (relink.CrowdFlow)
    flow: bool = True  # links predicted along the crowd flow (false: constant velocity, -0.8)
    flow_sigma_m: float = 2.0  # m, spatial kernel (1.0: -0.4 at sigma 0.1)
    flow_sigma_mps: float = 0.5  # m/s, velocity kernel (1.0: -1.9, 0.3: -0.7 at sigma 0.1)
    flow_own_weight: float = 0.2  # own velocity vs kernel-weighted neighbours (0.05: -0.6, 1: -0.4 at sigma 0.1)
    flow_qc: float = 0.05  # m^2/s, position variance growth along the flow in the link cost (not tuned)
    flow_prior_sigma_mps: float = 0.2  # m/s, flow prior on undetected velocities (0 = none: -0.9)
    # 2. re-linking (all of it: +0.24)
    max_gap_s: float = 3.0  # s, longest gap re-linked (as long as the fg tracker coasts; not tuned)
    link_qc: float = 0.02  # m^2/s^3, WNOA density across a gap (flow = false only; = motion_qc)
    link_gate_chi2: float = 18.5  # Mahalanobis gate on a link (4 dof: 99.9 %; not tuned)
    link_cost_max: float = 5.0  # links at this cost or more are not made (2 or 10: +0.06, within noise)
    max_speed_mps: float = 2.5  # m/s, speed gate of a link (a brisk walk; not tuned)
    free_tol_m: float = 0.25  # m, bridges and coasts may cut this deep into seen-free space (0.5: -0.3 at sigma 0.1)
    free_penalty: float = 2.0  # link cost per scan that saw the bridge's position free (not tuned)
    link_min_hits: int = 2  # tracklets with fewer detections are not linked (single-scan clutter; not tuned)
    min_hits: int = 6  # tracks with fewer detections are dropped (3: +0.05, 10: +0.03, within noise; MOTA best at 6)
    min_travel_m: float = 0.0  # m, tracks whose detections never get this far from their first are dropped
    # (0 = off; run_recording sets background.confirm_motion_m here when the background map is on: a recorded
    # bag's motion confirmation, with hindsight, so a walker's track keeps its still start)
    # 3. smoothing
    motion_qc: float = 0.02  # m^2/s^3, WNOA density of the whole-recording graph (0.1: +0.01 at sigma 0.1)
    vel_prior_sigma_mps: float = 2.0  # m/s, weak prior on a track's first velocity (not tuned)
    lm_max_iter: int = 10  # LM iterations (the Huber detections make it mildly nonlinear)
    occlusion: bool = True  # occlusion factors on undetected states deep in seen-free space (false: +0.01)
    occlusion_sigma_m: float = 0.1  # m, occlusion factor sigma (not tuned)
    occlusion_max_shift_m: float = 0.3  # m, a track whose occlusion factors move a detected state farther keeps the
    # solution without them (2 detection sigmas; not tuned: chosen from a real-bag diagnosis, docs/choices.md)
    coast_s: float = 1.0  # s, COASTING after a track's last detection (2: same IDF1, MOTA -0.2; 0 and no precoast: -1.2)
    precoast_s: float = 1.0  # s, ... and before its first (2: -0.1 at sigma 0.1)
    coast_exclusion_m: float = 0.6  # m, coasting stops this close to a detection (0.4: -0.0 in the first design)

    def __post_init__(self) -> None:
        # built directly by the smoother's callers: checked on construction by the shared table
        _check_section(self, "offline.")


@dataclass(frozen=True)
class SmoothingConfig:
    """A whole recording (``socialfg smooth``): which tracks the imputation uses and how often."""

    offline: bool = True  # the offline smoother's tracks (hindsight, pipeline.smoother); false = the online fg tracker's
    impute_period_s: float = 0.0  # impute every this many seconds (0 = every scan)
    hypotheses: int = 0  # H per imputed scan; 0 = imputation.hypotheses
    recording_walkable: bool = True  # a model without a walkable prior gets the recording's own (tracked positions)
    # dilation of that prior (a recording's tracks are few and noisy: wider than the dataset prior's)
    walkable_dilate_m: float = 0.5


@dataclass(frozen=True)
class Config:
    data: DataConfig = field(default_factory=DataConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)
    ties: TiesConfig = field(default_factory=TiesConfig)
    communities: CommunityConfig = field(default_factory=CommunityConfig)
    imputation: ImputationConfig = field(default_factory=ImputationConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    pcf: PcfConfig = field(default_factory=PcfConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    offline: OfflineConfig = field(default_factory=OfflineConfig)
    seed: int = 0


# The methods a run can score (evaluation.methods). socialfg.evaluation.runner.METHODS is the same
# tuple (a test holds them equal); it is spelled out here so that loading a config does not import
# the evaluation stack.
METHOD_NAMES = ("vanilla", "pcf", "ties", "fg", "fg_offline", "uniform")

# String keys: one of these.
_CHOICES = {
    "sensing.body_model": ("legs", "body"),
    "detection.detector": ("oracle", "geometric", "learned"),
    "evaluation.split": ("test", "validation"),
    "tracking.motion_model": ("ca", "cv"),
    "tracking.gate": ("mahalanobis", "distance"),
    "imputation.calibration_target": ("kernel", "disk"),
    "imputation.shadow_features": ("off", "near", "all"),
    "graph.robust": GRAPH_ROBUST_CHOICES,
    "graph.backend": ("batched", "gtsam"),
}
# Lists of names with known choices: not empty, no name twice, each one of these. data.sdd_labels is
# not here: SDD label names are the annotation files' own free text.
_NAME_CHOICES = {"evaluation.methods": METHOD_NAMES, "imputation.calibrate_trackers": ("fg", "fg_offline")}
_NAMES_MAY_BE_EMPTY = {"imputation.calibrate_trackers"}

# Ranges. Every int and float key has one: by default a number must be >= 0 (each key is a count,
# length, duration, rate, weight, noise level or probability; 0 is "off" or "none" where the field's
# comment says so). The tables below tighten that default.
#
# > 0 (an integer: >= 1): scales that divide or are squared into a covariance, gates, and counts
# that must be at least one for the stage to do anything.
_POSITIVE = {
    "data.train_fraction",
    "sensing.n_rays", "sensing.fov_deg", "sensing.range_max_m", "sensing.leg_radius_m", "sensing.body_radius_m",
    "sensing.cells_per_m", "sensing.window_half_m",
    "detection.min_visible_rays", "detection.min_segment_points", "detection.max_leg_radius_m",
    "detection.cutout_window_m", "detection.cutout_points", "detection.cutout_depth_m",  # cutouts divide by depth
    "detection.train_follow_lag_min_s", "detection.train_follow_lag_max_s",  # a lag of 0 puts the sensor in a body
    "detection.train_scans", "detection.train_epochs", "detection.train_batch", "detection.train_lr",
    # meas_noise_std_m = 0 makes the innovation covariance singular (the Mahalanobis gate inverts it)
    "tracking.meas_noise_std_m", "tracking.gate_chi2", "tracking.gate_distance_m",
    "tracking.birth_hits", "tracking.birth_window",
    "background.cell_m", "background.min_observed",
    "ties.t_c_s", "ties.r_max_m", "ties.r_bin_m", "ties.theta_bin_deg", "ties.padding",
    "communities.beta", "communities.knn_k",  # beta is the Mahalanobis eigenvalue across the velocity
    "imputation.r_s_m", "imputation.r_nav_m", "imputation.hypotheses", "imputation.sensor_sigma_m",
    "imputation.calibration_robots", "imputation.calibration_frames", "imputation.calibration_label_radius_m",
    "evaluation.kernel_sigma_m", "evaluation.match_radius_m", "evaluation.eval_period_s", "evaluation.robots",
    # graph: every number (noise scales, thresholds, iteration counts, window)
    "graph.window_s", "graph.detection_sigma_m", "graph.robust_k", "graph.motion_qc", "graph.tie_floor_sigma_m",
    "graph.lm_max_iter", "graph.lm_lambda0", "graph.lm_tol", "graph.tracker_max_coast_s",
    "graph.tracker_neighbours", "graph.tracker_tie_sigma",
    "pcf.sigma_m", "pcf.r_min_m", "pcf.r_max_m", "pcf.r_step_m", "pcf.tolerance", "pcf.max_failures",
    "pcf.max_darts", "pcf.train_frame_stride",
    "offline.tracklet_qc", "offline.tracklet_sigma_m", "offline.max_gap_s", "offline.link_qc", "offline.motion_qc",
    "offline.flow_sigma_m", "offline.flow_sigma_mps", "offline.flow_own_weight", "offline.vel_prior_sigma_mps",
    "offline.occlusion_sigma_m", "offline.occlusion_max_shift_m", "offline.min_hits", "offline.link_min_hits",
}
# Fractions, probabilities and blend weights: in [0, 1].
_UNIT_INTERVAL = {
    "data.validation_fraction", "sensing.dropout_prob", "sensing.mixed_pixel_prob", "detection.score_threshold",
    "detection.memory_alpha", "detection.stationary_memory_alpha", "detection.train_dropout_prob",
    "detection.train_follow_fraction",
    "background.static_ratio", "background.support_static_fraction", "ties.min_presence", "imputation.eps_s",
    "imputation.draw_min_q", "offline.weak_score",
}
_AT_LEAST = {"pcf.relax_factor": 1.0}  # the tolerance is multiplied by it: below 1 would tighten it
_AT_MOST = {
    "sensing.fov_deg": 360.0,  # a full turn
    "ties.eps_theta_deg": 180.0,  # a heading difference; cos() folds larger values back
    "ties.theta_bin_deg": 360.0,  # the histogram has 360 / this bins (at least one)
}
_BELOW = {"data.train_fraction": 1.0}  # 1 would leave no test part (data.split rejects it late)
# Allowed below 0, allowed infinite: none. No default is negative or infinite, and every "off" has a
# finite spelling (0 = off/none, sensing.grazing_dropout_deg >= 90 = off). A non-finite value would
# only surface later as NaNs, far from the key that caused them.
_MAY_BE_NEGATIVE: frozenset[str] = frozenset()
_MAY_BE_INFINITE: frozenset[str] = frozenset()

# Cross-field checks on the resolved config (file and overrides merged): (low key, high key, strict).
# Not here, on purpose: tracking.max_coast_in_view_s against tracking.max_coast_s. The in-view limit is
# shared with the fg tracker, whose coasting limit is graph.tracker_max_coast_s (3 s), and the offline
# smoother's shipped defaults put its in-view limit (0.5 s) above its first-pass miss limit (0.3 s):
# an in-view limit above a coasting limit is just inactive, not contradictory.
_ORDERED = (
    ("sensing.range_min_m", "sensing.range_max_m", True),  # no reading could lie between them
    ("pcf.r_min_m", "pcf.r_max_m", False),  # equal = a single radius (imputation.pcf.radii)
    ("data.validation_fraction", "data.train_fraction", True),  # validation is the end of the training range
    ("tracking.birth_hits", "tracking.birth_window", False),  # more hits than frames could never confirm
    ("ties.r_bin_m", "ties.r_max_m", False),  # a radial bin wider than the tie disk
    ("detection.train_follow_lag_min_s", "detection.train_follow_lag_max_s", False),
)
# (key, value, key that must then be > 0, why).
_NEEDS_POSITIVE = (
    ("evaluation.split", "validation", "data.validation_fraction", "the validation part would be empty"),
)


def to_dict(cfg: Config) -> dict[str, Any]:
    """The resolved config as plain JSON-able data."""
    d = dataclasses.asdict(cfg)
    return _lists(d)


def _lists(d):
    if isinstance(d, dict):
        return {k: _lists(v) for k, v in d.items()}
    if isinstance(d, tuple):
        return list(d)
    return d


def _coerce(dotted: str, typ: Any, value: Any) -> Any:
    name = getattr(typ, "__name__", str(typ))
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config key '{dotted}': expected true/false, found {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config key '{dotted}': expected an integer, found {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"config key '{dotted}': expected a number, found {value!r}")
        try:
            return float(value)
        except OverflowError:  # an int too large for a float
            raise ConfigError(f"config key '{dotted}': expected a finite number, found {value!r}") from None
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"config key '{dotted}': expected a string, found {value!r}")
        return value
    if str(typ).startswith("tuple"):
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"config key '{dotted}': expected a list of strings, found {value!r}")
        return tuple(value)
    raise ConfigError(f"config key '{dotted}': unsupported type {name}")


class _Range(NamedTuple):
    lo: float
    lo_open: bool
    hi: float
    hi_open: bool

    def holds(self, x: float) -> bool:
        above = x > self.lo if self.lo_open else x >= self.lo
        below = x < self.hi if self.hi_open else x <= self.hi
        return above and below

    def text(self, integer: bool) -> str:
        if self.hi == math.inf:
            bound = f"{'>' if self.lo_open else '>='} {self.lo:g}"
            return f"an integer {bound}" if integer else bound
        return f"a value in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"


def _range(dotted: str, integer: bool) -> _Range:
    """The allowed range of a numeric key, from the tables above."""
    lo = -math.inf if dotted in _MAY_BE_NEGATIVE else _AT_LEAST.get(dotted, 0.0)
    lo_open = dotted in _POSITIVE
    if integer and lo_open:  # say ">= 1", not "> 0", of a count
        lo, lo_open = math.floor(lo) + 1, False
    hi = _BELOW.get(dotted, _AT_MOST.get(dotted, 1.0 if dotted in _UNIT_INTERVAL else math.inf))
    return _Range(lo, lo_open, hi, dotted in _BELOW)


def _check_names(dotted: str, names: tuple[str, ...], valid: tuple[str, ...]) -> None:
    if not names:
        raise ConfigError(f"config key '{dotted}': expected at least one of {valid}, found none")
    for i, n in enumerate(names):
        if n not in valid:
            raise ConfigError(f"config key '{dotted}': expected names from {valid}, found {n!r}")
        if n in names[:i]:
            raise ConfigError(f"config key '{dotted}': expected each name once, found {n!r} more than once")


def _validate(dotted: str, value: Any) -> None:
    """Check one coerced value against the tables above."""
    if dotted in _CHOICES and value not in _CHOICES[dotted]:
        raise ConfigError(f"config key '{dotted}': expected one of {_CHOICES[dotted]}, found {value!r}")
    if dotted in _NAME_CHOICES and (value or dotted not in _NAMES_MAY_BE_EMPTY):
        _check_names(dotted, value, _NAME_CHOICES[dotted])
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value) and dotted not in _MAY_BE_INFINITE:
        raise ConfigError(f"config key '{dotted}': expected a finite number, found {value!r}")
    r = _range(dotted, isinstance(value, int))
    if not r.holds(value):
        raise ConfigError(f"config key '{dotted}': expected {r.text(isinstance(value, int))}, found {value!r}")


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _check_section(obj: Any, prefix: str) -> None:
    """Type and range of every field of one sub-config (``prefix`` = ``"graph."``)."""
    hints = _hints(type(obj))
    for f in fields(obj):
        dotted = f"{prefix}{f.name}"
        _validate(dotted, _coerce(dotted, hints[f.name], getattr(obj, f.name)))


def _get(cfg: Config, dotted: str) -> Any:
    return functools.reduce(getattr, dotted.split("."), cfg)


def _names(a: str, b: str) -> tuple[str, str]:
    """How a message calls two keys: by field name when they share a section."""
    (sa, _, fa), (sb, _, fb) = a.rpartition("."), b.rpartition(".")
    return (fa, fb) if sa == sb else (a, b)


def _check_pairs(cfg: Config) -> None:
    for lo_key, hi_key, strict in _ORDERED:
        lo, hi = _get(cfg, lo_key), _get(cfg, hi_key)
        if (lo >= hi) if strict else (lo > hi):
            a, b = _names(lo_key, hi_key)
            rule = "must be below" if strict else "must not exceed"
            raise ConfigError(f"config keys '{lo_key}' ({lo!r}) and '{hi_key}' ({hi!r}): {a} {rule} {b}")
    for key, value, needed, why in _NEEDS_POSITIVE:
        if _get(cfg, key) == value and not _get(cfg, needed) > 0:
            a, b = _names(key, needed)
            raise ConfigError(f"config keys '{key}' ({value!r}) and '{needed}' ({_get(cfg, needed)!r}): "
                              f"{a} = {value!r} needs {b} > 0 ({why})")


def check_config(cfg: Config) -> Config:
    """Check a whole config: every key's type and range, then the cross-field rules (``_ORDERED``,
    ``_NEEDS_POSITIVE``). ``load_config`` and ``merge_config`` end with it; a caller that builds a
    ``Config`` in code (``dataclasses.replace``) can call it too.

    Returns:
        ``cfg`` itself.
    Raises:
        ConfigError: the first bad key or pair, in one line.
    """
    hints = _hints(Config)
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            _check_section(value, f"{f.name}.")
        else:
            _validate(f.name, _coerce(f.name, hints[f.name], value))
    _check_pairs(cfg)
    return cfg


def _merge(obj: Any, data: dict[str, Any], prefix: str) -> Any:
    hints = _hints(type(obj))
    names = [f.name for f in fields(obj)]
    changes: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean '{prefix}{near[0]}'?" if near else f"; valid keys: {', '.join(names)}"
            raise ConfigError(f"unknown config key {dotted!r}{hint}")  # repr: a quoted TOML key may hold a newline
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"config key '{dotted}': expected a table, found {value!r}")
            changes[key] = _merge(current, value, f"{dotted}.")
        else:
            v = _coerce(dotted, hints[key], value)
            _validate(dotted, v)
            changes[key] = v
    return dataclasses.replace(obj, **changes)


def _nest(overrides: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for dotted, value in overrides.items():
        node = out
        parts = dotted.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"config key {dotted!r}: '{p}' is given both a value and sub-keys")
        node[parts[-1]] = value
    return out


def merge_config(cfg: Config, data: dict[str, Any]) -> Config:
    """Apply a nested dict of values to ``cfg``, validating every key and then the whole result."""
    return check_config(_merge(cfg, data, ""))


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> Config:
    """Defaults, then the TOML file at ``path``, then dotted ``overrides`` (``{"seed": 3}``).

    Each key is checked as it is merged; the cross-field rules (:func:`check_config`) run once on
    the result, so an override may resolve a pair the file alone would break.

    Raises:
        ConfigError: unreadable file, unknown key, wrong type, out-of-range value or contradictory
            pair of values.
    """
    cfg = Config()
    if path is not None:
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML ({exc})") from exc
        try:
            cfg = _merge(cfg, data, "")
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc
    if overrides:
        cfg = _merge(cfg, _nest(overrides), "")
    return check_config(cfg)
