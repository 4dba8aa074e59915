"""Engine configuration: pydantic models, YAML presets per sensor, and a stable hash.

Every field has a default that works on a 10 Hz spinning LiDAR indoors; presets only override
what differs per sensor. The documentation of each default lives in docs/engine.md.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from paloc.errors import ConfigError, InputFileError

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class InputConfig(_Strict):
    lidar_topic: str | None = None  # None: the only PointCloud2 topic in the bag
    imu_topic: str | None = None  # None: the only Imu topic; absent IMU allowed unless required
    require_imu: bool = False
    # 4x4 LiDAR->IMU(body) transform, row-major; None: read metadata.json next to the bag, else I
    T_imu_lidar: list[list[float]] | None = None
    min_range: float = 0.5
    max_range: float = 80.0
    min_points: int = 200  # scans with fewer valid points are skipped with a warning
    max_points: int = 40_000  # denser sweeps are thinned (evenly in firing order) before deskew
    start: float | None = None  # seconds from the bag start
    stop: float | None = None


class OdometryConfig(_Strict):
    source: Literal["kiss_icp", "external"] = "kiss_icp"
    voxel_size: float = 0.5  # KISS-ICP map voxel; scans are subsampled at 0.5x and 1.5x of it
    max_points_per_voxel: int = 20
    initial_threshold: float = 2.0
    min_motion_th: float = 0.1
    deskew: bool = True  # per-point times; IMU rotation when an IMU exists
    odom_topic: str | None = None  # external: nav_msgs/Odometry topic
    cloud_topic: str | None = None  # external: registered (body-frame) cloud topic
    sigma_rot: float = 0.002  # rad per frame, between-factor noise
    sigma_trans: float = 0.01  # m per frame
    sigma_degenerate: float = 0.3  # per frame, along directions the scan cannot constrain
    lambda_ref: float = 0.05  # normalised eigenvalue below which the sigmas grow as 1/sqrt
    imu_prediction_after: int = 10  # frames; then the next pose is predicted by the IMU


class MapFactorConfig(_Strict):
    enabled: bool = True
    map_voxel: float = 0.1  # prior map is downsampled once at load
    scan_voxel: float = 0.4  # scan points used for registration
    max_points: int = 3000  # after the voxel filter, evenly thinned to at most this many
    normal_neighbors: int = 10
    max_correspondence: float = 1.0  # m
    max_iterations: int = 10
    min_inliers: int = 100
    min_fitness: float = 0.3  # inlier share of the scan points; below: factor skipped
    robust: Literal["huber", "cauchy", "none"] = "cauchy"
    robust_k: float = 3.0  # on the whitened 6-DoF error (sigma units)
    point_kernel: float = 0.1  # m, Cauchy scale on point-to-plane residuals when building H
    sigma_floor_trans: float = 0.005  # m, lower bound on factor sigmas (map/model error)
    sigma_floor_rot: float = 0.0005  # rad
    degeneracy: bool = True  # False: always a full 6-DoF prior (ablation)
    de_thres: float = 0.02  # stage 1: spectrum measure D_e of eq. (1)
    eig_thres: float = 0.005  # per-direction normalised eigenvalue floor
    s_thres: float = 0.01  # stage 2: N_i / N_max below this flags translation axis i
    char_length: float = 3.0  # m, scales rotation eigenvalues to translation units
    # a flagged direction the scan still measures to within weak_sigma (m; rotation times
    # char_length) after inflating its sigma by weak_inflation is kept; 0: always dropped
    weak_sigma: float = 0.05
    weak_inflation: float = 1.5
    # map points whose 10-neighbourhood has a surface variation lambda_min / trace above this
    # are not planes (corners, edges, clutter) and carry no normal (~1e-4 on a wall, 0.02 at a
    # floor-wall corner)
    max_surface_variation: float = 0.005
    # m rms along the matched normal up to which a scan voxel is one surface; wider voxels
    # (across a corner) lose weight as spread_max^2 / spread
    spread_max: float = 0.05
    # pull of the registration back to its start pose, relative to the largest
    # (rotation-scaled) eigenvalue of H: holds the directions the scan cannot see
    anchor: float = 1e-5
    converged_rot: float = 1e-4  # rad: Gauss-Newton stops below this step ...
    converged_trans: float = 5e-4  # m: ... and this one


class ZuptConfig(_Strict):
    enabled: bool = True
    acc_std: float = 0.05  # m/s^2, std of |acc| over the frame below this -> still
    gyr_std: float = 0.01  # rad/s, and mean |gyr| below gyr_mean
    gyr_mean: float = 0.02
    odom_trans: float = 0.005  # m per frame from the front end
    odom_rot: float = 0.003  # rad per frame
    margin_frames: int = 3  # frames trimmed at both ends of a still run (slow starts/stops)
    sigma_vel: float = 0.001  # m/s, ZV
    sigma_nm_rot: float = 1e-4  # rad, NM
    sigma_nm_trans: float = 1e-3  # m, NM
    gravity: bool = True  # NG during stationary frames
    sigma_gravity: float = 0.01  # on e_dir and e_mag
    gravity_prior_sigma: float = 0.02  # g state prior around (0,0,-1): map is levelled
    # a map-factor direction whose information is below this share of its strongest
    # (rotation scaled by map_factor.char_length) is left out of the stillness test
    still_weak_ratio: float = 0.1


class ImuConfig(_Strict):
    enabled: bool = True  # ImuFactor between frames when an IMU exists
    gravity: float = 9.81
    acc_noise: float = 2e-3  # m/s^2/sqrt(Hz)
    gyr_noise: float = 2e-4  # rad/s/sqrt(Hz)
    acc_bias_walk: float = 1e-4
    gyr_bias_walk: float = 1e-5
    integration_sigma: float = 1e-4
    bias_prior_acc: float = 0.1
    bias_prior_gyr: float = 0.01
    # s per bias state (0: one per frame); longer lets the walk link carry a tight true walk
    bias_interval: float = 1.0
    # floors on the sigma of one bias link (m/s^2, rad/s): tighter links made ISAM2's
    # Cholesky report an indeterminate system on navigation-grade walks
    acc_link_sigma_min: float = 3e-5
    gyr_link_sigma_min: float = 3e-6


class InitConfig(_Strict):
    grid_step: float = 2.0  # m between position hypotheses
    yaw_steps: int = 24
    height: float = 1.0  # m above each detected floor
    coarse_voxel: float = 0.8
    max_hypotheses_refined: int = 16
    probe_points: int = 128  # scan points used to pre-score every hypothesis
    probe_range: float = 15.0  # m, probe points taken from within this range when possible
    probe_tolerance: float = 1.0  # m, a probe point within this of the map counts
    min_fitness: float = 0.6  # inlier share at 0.3 m after refinement
    max_rmse: float = 0.15  # m
    ambiguity_margin: float = 0.01  # a distinct runner-up this close in fitness: ambiguous
    # a distinct runner-up within this margin: the start is only tentative, and later scans
    # must confirm it (a deferred start; 0: take the best as it is)
    confirm_margin: float = 0.1
    confirm_hits: int = 2  # ... the same place found by this many later scans in a row
    # an accepted start must keep tracking (trusted registrations) over its first seconds of
    # motion: this long and this far, with no gap without a trusted registration over
    # confirm_gap s; otherwise it is confirmed against the other places that fit
    confirm_seconds: float = 3.0
    confirm_distance: float = 2.0
    confirm_gap: float = 1.0
    accel_window: float = 0.5  # s of IMU at the start used for roll/pitch
    # a start the first scan cannot fix (a corridor) is tracked from a candidate pose and
    # relocalised once a later scan can; given up after this many seconds of the bag
    deferred: bool = True
    deferred_seconds: float = 60.0
    deferred_every: int = 10  # frames between relocalisation tries of a deferred start ...
    deferred_moved: float = 0.5  # m ... once the estimate has moved this far
    # m: sigma of the first-pose prior along the body axes a given start cannot be checked on
    given_free_sigma: float = 1e-3
    floor_bin: float = 1.0  # m: floor points of one grid cell closer than this in z: one floor
    floor_min_points: int = 10  # floor points a cell needs to hold a hypothesis
    ground_below: float = 0.4  # m: probe points further below the sensor are floor
    fit_gate: float = 0.3  # m: inlier distance of the acceptance test
    pull_shift: float = 0.3  # m: the observability test shifts the pose this far ...
    pull_back: float = 0.05  # m: ... and the scan must pull it back to within this
    slide_step: float = 0.5  # m: offsets of the 1-D search along a free direction
    slide_refined: int = 6  # best offsets (1 m apart) refined per slide
    slide_fit_margin: float = 0.05  # fits this close to the best seed a slide (per yaw)
    weak_ratio: float = 0.1  # position information below this share of the strongest: weak
    prune_slack: float = 0.05  # a hypothesis' bound must be this far below the best fit


class TrackingConfig(_Strict):
    """Loss detection and recovery: when a map registration is trusted, when the front end
    is, and what is tried when neither is (docs/engine.md, "Loss detection and recovery")."""

    # a registration is trusted when its inlier share is at least min_fitness and at least
    # fitness_drop of the median of the last fitness_window trusted ones ...
    min_fitness: float = 0.5
    fitness_drop: float = 0.7
    fitness_window: int = 20
    # ... and it moved the prediction by less than the gate, which grows while no
    # registration is trusted (the prediction drifts)
    gate_trans: float = 0.15  # m
    gate_rot: float = 0.05  # rad
    gate_growth_trans: float = 0.2  # m per s without a trusted registration
    gate_growth_rot: float = 0.05  # rad per s
    # a front-end step farther than this from the IMU's (per frame, outside the directions
    # the scan cannot measure) is not linked; this many such frames in a row restart it
    odometry_gate_trans: float = 0.5  # m
    odometry_gate_rot: float = 0.1  # rad
    odometry_reset_after: int = 3
    recover: bool = True  # relocalise when no registration has been trusted for a while
    relocalise_after: float = 1.0  # s without a trusted registration before a local search
    relocalise_every: float = 1.0  # s between searches
    # a local search covers where the bridge can have drifted to: this radius (m) and yaw
    # (rad) around the prediction, growing per s without a trusted registration
    relocalise_radius: float = 0.5
    relocalise_radius_rate: float = 0.5
    relocalise_yaw: float = 0.05
    relocalise_yaw_rate: float = 0.03
    lost_after: float = 5.0  # s: then (or when the front end failed) the search is global ...
    global_every: float = 5.0  # s: ... at most this often
    reloc_sigma_trans: float = 0.05  # m: first-pose prior of a segment started by a search
    reloc_sigma_rot: float = 0.01  # rad
    reloc_sigma_vel: float = 0.5  # m/s: its velocity prior


class QualityConfig(_Strict):
    """What a run certifies (docs/engine.md, "Quality verdict")."""

    # frames without a trusted registration inside a gap this short (s) stay certified
    max_gap: float = 0.5
    check_points: int = 1024  # scan points kept per frame for the check at the final pose
    check_gate: float = 0.3  # m: inlier distance of that check
    # the final pose must fit the scan nearly as well as the registration did ...
    fit_drop: float = 0.1
    # ... and one registration step from it must move it by less than this along the
    # directions the scan measures
    max_correction_trans: float = 0.05  # m
    max_correction_rot: float = 0.01  # rad
    # largest marginal position sigma (m) of a certified frame (the directions the scan does
    # not measure are held by the IMU and the odometry; their growth ends certification)
    max_sigma: float = 0.03
    # verdict: pass needs this certified coverage and no uncertified gap longer than
    # pass_max_gap (s); below degraded_coverage the run fails
    pass_coverage: float = 0.99
    pass_max_gap: float = 5.0
    degraded_coverage: float = 0.9


class GraphConfig(_Strict):
    relinearize_threshold: float = 0.01
    relinearize_skip: int = 1
    batch_smoothing: bool = True
    batch_max_iterations: int = 30
    prior_sigma_rot: float = 0.01
    prior_sigma_trans: float = 0.05


class OutputConfig(_Strict):
    map_voxel: float = 0.1
    assemble_map: bool = True
    map_every: int = 1  # use every n-th scan for the assembled map
    max_points_per_frame: int = 8000  # per-scan points kept (after the voxel) for the map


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
    num_threads: int = 2

    def config_hash(self) -> str:
        """Short sha256 of the canonical JSON, recorded in run.json to tell runs apart."""
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _deep_merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError as error:
        raise InputFileError(path, f"cannot read config ({error.strerror})") from error
    except yaml.YAMLError as error:
        raise InputFileError(path, f"not valid YAML ({error})") from error
    if not isinstance(data, dict):
        raise InputFileError(path, "config must be a YAML mapping")
    return data


def list_presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def load_config(
    path: str | Path | None = None, preset: str | None = None, overrides: dict | None = None
) -> EngineConfig:
    """Defaults <- preset <- file <- overrides. The file may name a preset itself."""
    data: dict = {}
    file_data = _read_yaml(Path(path)) if path else {}
    preset = preset or file_data.get("preset")
    if preset:
        preset_path = PRESET_DIR / f"{preset}.yaml"
        if not preset_path.exists():
            raise ConfigError("preset", f"unknown preset {preset!r}; known: {list_presets()}")
        data = _deep_merge(data, _read_yaml(preset_path))
    data = _deep_merge(data, file_data)
    data = _deep_merge(data, overrides or {})
    data["preset"] = preset
    try:
        return EngineConfig.model_validate(data)
    except ValidationError as error:
        first = error.errors()[0]
        field = ".".join(str(p) for p in first["loc"])
        raise ConfigError(field, first["msg"]) from error
