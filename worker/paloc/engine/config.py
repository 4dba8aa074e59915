"""Engine configuration: the pydantic models of every tuning value, and a stable hash.

Every field has a default that works on a 10 Hz spinning LiDAR indoors; presets only override
what differs per sensor. The documentation of each default lives in docs/engine.md.
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)

from paloc.core.rigid import rigid_problem

MAX_YAW_PROBE_WORK = 65_536  # init.yaw_steps x init.probe_points (the default is 3072)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class InputConfig(_Strict):
    lidar_topic: str | None = None  # None: the only PointCloud2 topic in the bag
    imu_topic: str | None = None  # None: the only Imu topic; absent IMU allowed unless required
    require_imu: bool = False
    # 4x4 LiDAR->IMU(body) transform, row-major; None: the bag's /tf_static, else metadata.json
    # next to the bag, else identity
    T_imu_lidar: list[list[float]] | None = None
    imu_acc_unit: Literal["auto", "m/s^2", "g"] = "auto"  # auto: from the norm when still
    # s the IMU stamps are ahead of the LiDAR stamps (subtracted from them); `paloc inspect`
    # estimates it
    imu_time_offset: float = Field(0.0, ge=-1.0, le=1.0)
    min_range: float = Field(0.5, ge=0, le=1000)
    max_range: float = Field(80.0, gt=0, le=10_000)
    min_points: int = Field(200, ge=0, le=10**7)  # sparser scans are skipped (warning)
    max_points: int = Field(40_000, ge=1, le=10**7)  # denser: thinned evenly in firing order
    start: float | None = Field(None, ge=0, le=1e7)  # seconds from the bag start
    stop: float | None = Field(None, gt=0, le=1e7)

    @field_validator("T_imu_lidar")
    @classmethod
    def _rigid(cls, v: list[list[float]] | None) -> list[list[float]] | None:
        if v is not None and (problem := rigid_problem(v)) is not None:
            raise ValueError(problem)
        return v

    @field_validator("stop")
    @classmethod
    def _after_start(cls, v: float | None, info: ValidationInfo) -> float | None:
        start = info.data.get("start")
        if v is not None and start is not None and v <= start:
            raise ValueError(f"must be after input.start ({start:g} s), got {v:g} s")
        return v


class OdometryConfig(_Strict):
    source: Literal["kiss_icp", "external"] = "kiss_icp"
    voxel_size: float = Field(0.5, ge=0.01, le=10)  # KISS-ICP map voxel; scans at 0.5x, 1.5x of it
    # KISS-ICP's correspondences are searched among the points of 27 voxels: 5 per voxel
    # instead of KISS-ICP's 20 is a quarter of the search and registers as well on the suite
    max_points_per_voxel: int = Field(5, ge=1, le=100)
    # KISS-ICP stops when a Gauss-Newton step is below this (norm of [rad, m]); from the
    # IMU-rotated prediction 1e-3 is as accurate as KISS-ICP's 1e-4 and needs half the steps
    icp_convergence: float = Field(1e-3, gt=0, le=1)
    icp_max_iterations: int = Field(500, ge=1, le=1000)
    # registration cost is points x iterations: a wide outdoor sweep gives 4x the voxels of a
    # room and needs no more of them to be registered well; thinned evenly beyond this
    max_source_points: int = Field(600, ge=100, le=10**8)
    initial_threshold: float = Field(2.0, gt=0, le=100)
    min_motion_th: float = Field(0.1, ge=0, le=100)
    deskew: bool = True  # per-point times; IMU rotation when an IMU exists
    # register sweeps in a second process, ahead of the back end (same results, second core)
    parallel: bool = True
    odom_topic: str | None = None  # external: nav_msgs/Odometry topic
    cloud_topic: str | None = None  # external: registered (body-frame) cloud topic
    sigma_rot: float = Field(0.002, gt=0, le=10)  # rad per frame, between-factor noise
    sigma_trans: float = Field(0.01, gt=0, le=100)  # m per frame
    sigma_degenerate: float = Field(0.3, gt=0, le=100)  # per frame, along unconstrained directions
    lambda_ref: float = Field(0.05, gt=0, le=1)  # normalised eigenvalue; below: sigma ~ 1/sqrt
    imu_prediction_after: int = Field(10, ge=0, le=10**6)  # frames; then the IMU predicts poses


class MapFactorConfig(_Strict):
    enabled: bool = True
    map_voxel: float = Field(0.1, ge=0.01, le=10)  # prior map is downsampled once at load
    scan_voxel: float = Field(0.4, ge=0.01, le=10)  # scan points used for registration
    max_points: int = Field(3000, ge=10, le=10**6)  # after the voxel filter, thinned to this
    normal_neighbors: int = Field(10, ge=3, le=200)
    max_correspondence: float = Field(1.0, gt=0, le=100)  # m
    # m: the registration goes on at this gate once converged at max_correspondence (None: off)
    fine_correspondence: float | None = Field(0.3, gt=0, le=100)
    max_iterations: int = Field(10, ge=1, le=100)
    min_inliers: int = Field(100, ge=0, le=10**7)
    min_fitness: float = Field(0.3, ge=0, le=1)  # fitness (share within fit_gate); below: skipped
    robust: Literal["huber", "cauchy", "none"] = "cauchy"
    robust_k: float = Field(3.0, gt=0, le=1000)  # on the whitened 6-DoF error (sigma units)
    point_kernel: float = Field(0.1, gt=0, le=100)  # m, Cauchy scale on point-to-plane residuals
    sigma_floor_trans: float = Field(0.005, gt=0, le=10)  # m, factor sigma floor (map/model error)
    sigma_floor_rot: float = Field(0.0005, gt=0, le=10)  # rad
    degeneracy: bool = True  # False: always a full 6-DoF prior (ablation)
    de_thres: float = Field(0.02, ge=0, le=1)  # stage 1: spectrum measure D_e of eq. (1)
    eig_thres: float = Field(0.005, ge=0, le=1)  # per-direction normalised eigenvalue floor
    s_thres: float = Field(0.01, ge=0, le=1)  # stage 2: N_i / N_max below flags axis i
    char_length: float = Field(3.0, gt=0, le=1000)  # m, rotation eigenvalues to translation units
    # a flagged direction the scan still measures to within weak_sigma (m; rotation times
    # char_length) after inflating its sigma by weak_inflation is kept; 0: always dropped
    weak_sigma: float = Field(0.05, ge=0, le=100)
    weak_inflation: float = Field(1.5, ge=1, le=1000)
    # a map point carries a normal where its neighbourhood is a plane: thinner than this
    # share of its narrower width (a scan ring's line, a corner, a bush are not) ...
    max_thickness_ratio: float = Field(0.35, gt=0, le=1)
    # ... and at most this many times the map's own noise thick (its median plane thickness)
    noise_multiple: float = Field(4.0, gt=0, le=1000)
    # m: the scan's own sigma along a normal; a residual's weight is point_sigma^2 over that
    # plus its map plane's thickness and tilt (MapMatcher.plane_weights)
    point_sigma: float = Field(0.02, gt=0, le=10)
    fit_gate: float = Field(0.3, gt=0, le=100)  # m: a scan cell this near the map fits it
    # m rms along the matched normal up to which a scan voxel is one surface; wider voxels
    # (across a corner) lose weight as spread_max^2 / spread
    spread_max: float = Field(0.05, gt=0, le=10)
    # pull of the registration back to its start pose, relative to the largest
    # (rotation-scaled) eigenvalue of H: holds the directions the scan cannot see
    anchor: float = Field(1e-5, ge=0, le=1)
    converged_rot: float = Field(1e-4, gt=0, le=1)  # rad: Gauss-Newton stops below this step
    converged_trans: float = Field(5e-4, gt=0, le=10)  # m: ... and this one


class ZuptConfig(_Strict):
    enabled: bool = True
    acc_std: float = Field(0.05, ge=0, le=100)  # m/s^2, std of |acc| in a frame below -> still
    gyr_std: float = Field(0.01, ge=0, le=100)  # rad/s, and mean |gyr| below gyr_mean
    gyr_mean: float = Field(0.02, ge=0, le=100)
    odom_trans: float = Field(0.005, ge=0, le=100)  # m per frame from the front end
    odom_rot: float = Field(0.003, ge=0, le=10)  # rad per frame
    margin_frames: int = Field(3, ge=0, le=10_000)  # frames trimmed at both ends of a still run
    sigma_vel: float = Field(0.001, gt=0, le=100)  # m/s, ZV
    sigma_nm_rot: float = Field(1e-4, gt=0, le=10)  # rad, NM
    sigma_nm_trans: float = Field(1e-3, gt=0, le=100)  # m, NM
    gravity: bool = True  # NG during stationary frames
    sigma_gravity: float = Field(0.01, gt=0, le=10)  # on e_dir and e_mag
    gravity_prior_sigma: float = Field(0.02, gt=0, le=10)  # g prior near (0,0,-1): map is levelled
    # a map-factor direction whose information is below this share of its strongest
    # (rotation scaled by map_factor.char_length) is left out of the stillness test
    still_weak_ratio: float = Field(0.1, gt=0, le=1)


class ImuConfig(_Strict):
    enabled: bool = True  # ImuFactor between frames when an IMU exists
    gravity: float = Field(9.81, ge=1, le=30)
    acc_noise: float = Field(2e-3, gt=0, le=10)  # m/s^2/sqrt(Hz)
    gyr_noise: float = Field(2e-4, gt=0, le=10)  # rad/s/sqrt(Hz)
    acc_bias_walk: float = Field(1e-4, gt=0, le=10)
    gyr_bias_walk: float = Field(1e-5, gt=0, le=10)
    integration_sigma: float = Field(1e-4, gt=0, le=10)
    bias_prior_acc: float = Field(0.1, gt=0, le=100)
    bias_prior_gyr: float = Field(0.01, gt=0, le=100)
    # s per bias state (0: one per frame); longer lets the walk link carry a tight true walk
    bias_interval: float = Field(1.0, ge=0, le=3600)
    # floors on the sigma of one bias link (m/s^2, rad/s): tighter links made ISAM2's
    # Cholesky report an indeterminate system on navigation-grade walks
    acc_link_sigma_min: float = Field(3e-5, gt=0, le=10)
    gyr_link_sigma_min: float = Field(3e-6, gt=0, le=10)
    max_gap: float = Field(0.05, gt=0, le=10)  # s: a longer gap between samples breaks the link
    # saturated axes and impact spikes found (engine/imu_outliers.py), replaced by the local
    # level, their frame's IMU factor down-weighted, left out of the stillness test
    outlier_detection: bool = True
    # the sensor's range (m/s^2, rad/s): a value at it or beyond is saturated; None: the
    # stream's own clip level only
    acc_range: float | None = Field(None, gt=0, le=1e4)
    gyr_range: float | None = Field(None, gt=0, le=1e3)
    spike_window: int = Field(9, ge=3, le=101)  # samples of the running median (odd)
    spike_k: float = Field(10.0, gt=0, le=1000)  # a spike: this many local spreads off it
    # floors of the local spread (a sigma): a still IMU's noise is never a spike
    spike_floor_acc: float = Field(0.5, gt=0, le=1000)  # m/s^2
    spike_floor_gyr: float = Field(0.05, gt=0, le=100)  # rad/s
    # how far off a flagged sample's value is taken to be in the IMU factor (m/s^2, rad/s;
    # a sample, not a density: 20 m/s^2 is 0.05 m/s of velocity over one 400 Hz sample)
    outlier_acc_sigma: float = Field(20.0, gt=0, le=1e4)
    outlier_gyr_sigma: float = Field(2.0, gt=0, le=1e3)

    @field_validator("spike_window")
    @classmethod
    def _odd_window(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("must be odd (a median centred on the sample)")
        return v


class InitConfig(_Strict):
    grid_step: float = Field(2.0, ge=0.25, le=1000)  # m between position hypotheses
    yaw_steps: int = Field(24, ge=1, le=360)
    # m above each detected floor; None: the first scan's ground gives it (carrier_height),
    # else every one of fallback_heights is searched
    height: float | None = Field(None, ge=0, le=100)
    fallback_heights: list[Annotated[float, Field(ge=0, le=100)]] = Field(
        [0.4, 0.8, 1.2, 1.6, 2.0, 2.4], min_length=1, max_length=12
    )  # every carrier from 0.2 to 2.6 m within 0.2 m of one of them
    max_height: float = Field(3.0, gt=0, le=100)  # m: the ground is searched this far below
    coarse_voxel: float = Field(0.8, ge=0.05, le=100)
    max_hypotheses_refined: int = Field(16, ge=1, le=1000)
    # the best pre-scored hypotheses aligned quickly and ranked by their fit before the full
    # refinement of the best max_hypotheses_refined
    aligned_hypotheses: int = Field(256, ge=1, le=10_000)
    probe_points: int = Field(128, ge=1, le=4096)  # scan points used to pre-score every hypothesis
    probe_range: float = Field(15.0, gt=0, le=1000)  # m, probe points from within this range
    probe_tolerance: float = Field(1.0, gt=0, le=100)  # m, a probe point this near the map counts
    min_fitness: float = Field(0.6, ge=0, le=1)  # inlier share at 0.3 m after refinement
    max_rmse: float = Field(0.15, gt=0, le=100)  # m
    ambiguity_margin: float = Field(0.01, ge=0, le=1)  # a distinct runner-up this close: ambiguous
    # a distinct runner-up within this margin: the start is only tentative, and later scans
    # must confirm it (0: take the best as it is)
    confirm_margin: float = Field(0.1, ge=0, le=1)
    confirm_hits: int = Field(2, ge=1, le=100)  # ... by this many later scans in a row
    confirm_places: int = Field(4, ge=2, le=100)  # the best places that fitted take part
    confirm_tries: int = Field(20, ge=1, le=1000)  # later scans tried, at most
    # an accepted start must keep tracking (trusted registrations) over its first seconds of
    # motion: this long and this far, with no gap without a trusted registration over
    # confirm_gap s; otherwise it is confirmed against the other places that fit
    confirm_seconds: float = Field(3.0, ge=0, le=3600)
    confirm_distance: float = Field(2.0, ge=0, le=1000)
    confirm_gap: float = Field(1.0, gt=0, le=3600)
    accel_window: float = Field(0.5, gt=0, le=60)  # s of IMU at the start used for roll/pitch
    # a start the first scan cannot fix (a corridor) is tracked from a candidate pose and
    # relocalised once a later scan can; given up after this many seconds of the bag
    deferred: bool = True
    deferred_seconds: float = Field(60.0, ge=0, le=86_400)
    deferred_every: int = Field(10, ge=1, le=10_000)  # frames between tries of a deferred start
    deferred_moved: float = Field(0.5, ge=0, le=1000)  # m ... once the estimate moved this far
    # m: sigma of the first-pose prior along the body axes a given start cannot be checked on
    given_free_sigma: float = Field(1e-3, gt=0, le=10)
    floor_bin: float = Field(1.0, ge=0.05, le=100)  # m: floor points this close in z: one floor
    floor_min_points: int = Field(10, ge=1, le=10**6)  # floor points a hypothesis cell needs
    ground_below: float = Field(0.4, ge=0, le=100)  # m: probe points further below are floor
    fit_gate: float = Field(0.3, gt=0, le=100)  # m: inlier distance of the acceptance test
    pull_shift: float = Field(0.3, gt=0, le=100)  # m: the observability test shifts this far
    pull_back: float = Field(0.05, gt=0, le=100)  # m: ... and the scan must pull it back so near
    slide_step: float = Field(0.5, ge=0.05, le=100)  # m: offsets of the search along a free line
    slide_refined: int = Field(6, ge=1, le=100)  # best offsets (1 m apart) refined per slide
    slide_fit_margin: float = Field(0.05, ge=0, le=1)  # fits this close to the best are slid
    weak_ratio: float = Field(0.1, gt=0, le=1)  # position information below this share: weak
    prune_slack: float = Field(0.05, ge=0, le=1)  # bound this far below the best: pruned

    @model_validator(mode="after")
    def _bounded_search(self) -> InitConfig:
        # the pre-score holds a probe point per yaw per kept hypothesis: the product, not
        # either factor, is what the memory of the search grows with
        work = self.yaw_steps * self.probe_points
        if work > MAX_YAW_PROBE_WORK:
            raise ValueError(
                f"init.yaw_steps x init.probe_points is {work}, at most {MAX_YAW_PROBE_WORK} "
                f"(the start search's memory grows with it)"
            )
        return self


class TrackingConfig(_Strict):
    """Loss detection and recovery: when a map registration is trusted, when the front end
    is, and what is tried when neither is (docs/engine.md, "Loss detection and recovery")."""

    # a registration is trusted when its inlier share is at least min_fitness and at least
    # fitness_drop of the median of the last fitness_window trusted ones ...
    min_fitness: float = Field(0.5, ge=0, le=1)
    fitness_drop: float = Field(0.7, ge=0, le=1)
    fitness_window: int = Field(20, ge=1, le=10_000)
    # ... and it moved the prediction by less than the gate, which grows while no
    # registration is trusted (the prediction drifts)
    gate_trans: float = Field(0.15, gt=0, le=100)  # m
    gate_rot: float = Field(0.05, gt=0, le=10)  # rad
    gate_growth_trans: float = Field(0.2, ge=0, le=100)  # m per s without a trusted registration
    gate_growth_rot: float = Field(0.05, ge=0, le=10)  # rad per s
    # a front-end step farther than this from the IMU's (per frame, outside the directions
    # the scan cannot measure) is not linked; this many such frames in a row restart it
    odometry_gate_trans: float = Field(0.5, gt=0, le=100)  # m
    odometry_gate_rot: float = Field(0.1, gt=0, le=10)  # rad
    odometry_reset_after: int = Field(3, ge=1, le=10_000)
    # the IMU's step checks the front end's only this long (s) after a trusted registration
    # (later its velocity is no longer held), and a failed front end restarts this often
    odometry_check_within: float = Field(1.0, ge=0, le=3600)
    restart_every: float = Field(2.0, ge=0, le=3600)
    recover: bool = True  # relocalise when no registration has been trusted for a while
    relocalise_after: float = Field(1.0, ge=0, le=3600)  # s untrusted before a local search
    relocalise_every: float = Field(1.0, gt=0, le=3600)  # s between searches
    # a local search covers where the bridge can have drifted to: this radius (m) and yaw
    # (rad) around the prediction, growing per s without a trusted registration
    relocalise_radius: float = Field(0.5, gt=0, le=1000)
    relocalise_radius_rate: float = Field(0.5, ge=0, le=100)
    relocalise_yaw: float = Field(0.05, gt=0, le=3.1416)
    relocalise_yaw_rate: float = Field(0.03, ge=0, le=10)
    lost_after: float = Field(5.0, gt=0, le=86_400)  # s: then (or after a front-end failure)
    # m: a gap whose bridge ends within this of the re-acquired registration was bridged,
    # farther it was lost
    bridge_tolerance: float = Field(0.3, gt=0, le=1000)
    global_every: float = Field(5.0, gt=0, le=86_400)  # s: the search is global, this often
    reloc_sigma_trans: float = Field(0.05, gt=0, le=100)  # m: prior of a searched segment
    reloc_sigma_rot: float = Field(0.01, gt=0, le=10)  # rad
    reloc_sigma_vel: float = Field(1.0, gt=0, le=100)  # m/s: its velocity prior


class QualityConfig(_Strict):
    """What a run certifies (docs/engine.md, "Quality verdict")."""

    # frames without a trusted registration inside a gap this short (s) stay certified
    max_gap: float = Field(0.5, ge=0, le=3600)
    check_points: int = Field(512, ge=16, le=10**5)  # scan points kept per frame for the check
    check_gate: float = Field(0.3, gt=0, le=100)  # m: inlier distance of that check
    # the final pose must fit the scan nearly as well as the registration did ...
    fit_drop: float = Field(0.1, ge=0, le=1)
    # ... and stay this close to the registered pose along the directions the registration
    # pins to within offset_sigma (m; rotation times map_factor.char_length)
    max_offset_trans: float = Field(0.05, gt=0, le=100)  # m
    max_offset_rot: float = Field(0.01, gt=0, le=10)  # rad
    offset_sigma: float = Field(0.01, gt=0, le=100)
    # farther than this from the registration the frame counts as lost, not just uncertified
    lost_offset_trans: float = Field(0.5, gt=0, le=1000)  # m
    lost_offset_rot: float = Field(0.1, gt=0, le=10)  # rad
    # largest marginal position sigma (m) of a certified frame (the directions the scan does
    # not measure are held by the IMU and the odometry; their growth ends certification)
    max_sigma: float = Field(0.03, gt=0, le=100)
    # share of the map's own noise (PriorMap.noise) a registered frame keeps as an error its
    # neighbours share, added to its covariance (uncertainty.widened)
    map_error_share: float = Field(0.1, ge=0, le=10)
    # verdict: pass needs this certified coverage and no uncertified gap longer than
    # pass_max_gap (s); below degraded_coverage the run fails
    pass_coverage: float = Field(0.99, ge=0, le=1)
    pass_max_gap: float = Field(5.0, ge=0, le=86_400)
    degraded_coverage: float = Field(0.9, ge=0, le=1)


class GraphConfig(_Strict):
    relinearize_threshold: float = Field(0.01, gt=0, le=10)
    relinearize_skip: int = Field(1, ge=1, le=1000)
    # the online solver keeps the states of the last lag_seconds (older ones are marginalised:
    # its cost per frame stays flat); the batch pass at the end solves the whole graph
    lag_seconds: float = Field(10.0, gt=0, le=10**6)
    # ISAM2's elimination: gtsam's Cholesky calls a clique indeterminate when its last pivot
    # is 2^12 times below the one before, which a long bridge reaches (the stiff IMU next to
    # a position known to 0.1 m); QR has no such test
    factorization: Literal["qr", "cholesky"] = "qr"
    batch_smoothing: bool = True
    batch_max_iterations: int = Field(30, ge=0, le=1000)
    prior_sigma_rot: float = Field(0.01, gt=0, le=10)
    prior_sigma_trans: float = Field(0.05, gt=0, le=1000)
    # a numerical failure that stabilising does not fix starts a new segment at the newest
    # frame: its pose prior (m, rad; growing per s without a trusted registration), its
    # velocity prior (m/s; the bias gets imu.bias_prior_*), and the frames this close (s)
    # to the failure are not certified
    recovery_sigma_trans: float = Field(0.05, gt=0, le=1000)
    recovery_sigma_rot: float = Field(0.01, gt=0, le=10)
    recovery_drift_trans: float = Field(0.1, ge=0, le=100)
    recovery_drift_rot: float = Field(0.01, ge=0, le=10)
    recovery_sigma_vel: float = Field(1.0, gt=0, le=100)
    recovery_flag_seconds: float = Field(1.0, ge=0, le=3600)


class OutputConfig(_Strict):
    map_voxel: float = Field(0.1, ge=0.01, le=10)
    assemble_map: bool = True
    map_every: int = Field(1, ge=1, le=10**6)  # use every n-th scan for the assembled map
    max_points_per_frame: int = Field(8000, ge=1, le=10**6)  # per-scan points kept for the map
    # each frame's own points in scans.npz, for a viewer's current-scan overlay (0: none)
    scan_points: int = Field(1000, ge=0, le=10**5)


class EngineConfig(_Strict):
    preset: str | None = None
    input: InputConfig = Field(default_factory=InputConfig)
    odometry: OdometryConfig = Field(default_factory=OdometryConfig)
    map_factor: MapFactorConfig = Field(default_factory=MapFactorConfig)
    zupt: ZuptConfig = Field(default_factory=ZuptConfig)
    imu: ImuConfig = Field(default_factory=ImuConfig)
    init: InitConfig = Field(default_factory=InitConfig)
    graph: GraphConfig = Field(default_factory=GraphConfig)
    output: OutputConfig = Field(default_factory=OutputConfig)
    tracking: TrackingConfig = Field(default_factory=TrackingConfig)
    quality: QualityConfig = Field(default_factory=QualityConfig)
    num_threads: int = Field(2, ge=1, le=64)

    def config_hash(self) -> str:
        """Short sha256 of the canonical JSON, recorded in run.json to tell runs apart."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]
