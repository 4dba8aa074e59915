"""The configuration of a simulated sequence: every value that defines its files.

``SimConfig`` is what ``paloc simulate``, the service's demo, the procedural worlds and the
tests build and validate before anything is simulated (an IMU rate whose period divides the
scan period, a start on a scan boundary, fields that belong to fixed scenes, to procedural
worlds or to scanned worlds); the same config and seed give the same files.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from paloc.sim.lidar_models import get_model

IMU_RATES = (200, 250, 320, 400)  # 1e9 / rate is an integer number of ns dividing 0.1 s
SCAN_PERIOD_NS = 100_000_000
IMU_TOPIC = "/imu/data"
PROCEDURAL_MIN_SECONDS = 5.0
SCANNED_FIELDS = frozenset(
    {
        "scan_map",
        "scan_origin",
        "scan_radius",
        "scan_map_voxel",
        "scan_mesh_depth",
        "scan_density_quantile",
        "scan_moved_object",
    }
)
TLS_FIELDS = frozenset({"map_resolution", "map_noise", "tls_step_deg"})  # a TLS-made map's
# FusionPortable's LiDAR->IMU translation; a small rotation so the extrinsic is not identity
DEFAULT_EXTRINSIC_XYZ = (-0.0369, 0.0079, -0.0228)
DEFAULT_EXTRINSIC_RPY_DEG = (0.6, -0.9, 1.4)


class SimConfig(BaseModel):
    """Everything that defines a simulated sequence; the same config and seed give the same
    files."""

    model_config = ConfigDict(extra="forbid")

    world: Literal["scene", "procedural", "scanned"] = Field(
        "scene", description="a fixed scene, a world drawn from the seed, or a real scan meshed"
    )
    scene: Literal["mcr", "corridor", "multilevel", "campus"] = "mcr"
    rooms: int | None = Field(None, ge=1, le=12, description="procedural: rooms (drawn 3-8)")
    people: int | None = Field(None, ge=0, le=20, description="procedural: people (drawn 0-6)")
    platform: Literal["handheld", "quadruped"] = "handheld"
    carrier_height: float | None = Field(
        None, ge=0.2, le=3.0, description="IMU above the floor, m (the platform's by default)"
    )
    lidar: Literal["os1-128", "os1-64", "os1-32", "vlp16", "hdl32", "hesai"] = "vlp16"
    seconds: float = Field(20.0, gt=0, le=3600)
    seed: int = 0
    columns: int | None = Field(None, description="Ouster: 512, 1024 or 2048; others: firings")
    range_noise: float = Field(0.03, ge=0, description="LiDAR range noise sigma, m")
    dropout: float = Field(0.01, ge=0, lt=1, description="random no-return probability")
    imu_rate: int = 400
    acc_noise_density: float = Field(1.15e-3, ge=0)
    acc_bias_rw: float = Field(3.73e-5, ge=0)
    gyro_noise_density: float = Field(5.08e-5, ge=0)
    gyro_bias_rw: float = Field(6.51e-7, ge=0)
    acc_bias_sigma: float = Field(0.01, ge=0, description="initial acc bias drawn per axis")
    gyro_bias_sigma: float = Field(2e-4, ge=0, description="initial gyro bias drawn per axis")
    gravity: float = 9.81
    noiseless: bool = Field(False, description="zero every noise, dropout and bias")
    formats: list[Literal["ros1", "mcap", "sqlite"]] = Field(default_factory=lambda: ["ros1"])
    map_resolution: float = Field(0.025, gt=0)
    map_noise: float = Field(0.003, ge=0, description="TLS range noise sigma, m")
    tls_step_deg: float | None = Field(None, gt=0, description="TLS angular step (scene's)")
    write_map: bool = True
    write_bags: bool = True
    stationary_seconds: float = Field(3.0, ge=3.0)
    speed: float | None = Field(None, gt=0, description="cruise speed (platform's range)")
    path_start: float | None = Field(None, description="arc length along the scene path at t0")
    start_time: float = Field(1_700_000_000.0, ge=0)
    extrinsic_xyz: tuple[float, float, float] = DEFAULT_EXTRINSIC_XYZ
    extrinsic_rpy_deg: tuple[float, float, float] = DEFAULT_EXTRINSIC_RPY_DEG
    lidar_topic: str | None = None
    imu_topic: str = IMU_TOPIC
    overwrite: bool = False
    # scanned worlds (paloc.sim.scanned): the world is a mesh of real points, the map the points
    scan_map: Path | None = Field(None, description="scanned: the real point cloud (a map file)")
    scan_origin: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="scanned: where the scanner stood (normals face it)"
    )
    scan_radius: float = Field(
        60.0, gt=0, description="scanned: real points kept within this horizontal distance, m"
    )
    scan_map_voxel: float = Field(0.03, gt=0, description="scanned: prior map voxel, m")
    scan_mesh_depth: int | None = Field(
        None, ge=5, le=12, description="scanned: Poisson octree depth (from the extent)"
    )
    scan_density_quantile: float = Field(
        0.1, ge=0, lt=1, description="scanned: share of least-supported mesh vertices trimmed"
    )
    scan_moved_object: bool = Field(
        False, description="scanned: a car in the world near the route, not in the map"
    )

    @field_validator("imu_rate")
    @classmethod
    def _rate(cls, v: int) -> int:
        if v not in IMU_RATES:
            raise ValueError(f"imu_rate must be one of {IMU_RATES} (its period must divide 0.1 s)")
        return v

    @field_validator("start_time")
    @classmethod
    def _start(cls, v: float) -> float:
        ns = round(v * 1e9)
        if ns % SCAN_PERIOD_NS:
            raise ValueError("start_time must be a multiple of 0.1 s")
        return v

    @field_validator("formats")
    @classmethod
    def _formats(cls, v: list[str]) -> list[str]:
        if not v:
            raise ValueError("give at least one format")
        return list(dict.fromkeys(v))

    @model_validator(mode="after")
    def _check(self) -> SimConfig:
        scanned = SCANNED_FIELDS & self.model_fields_set
        if self.world == "scanned":
            self._check_scanned()
        elif scanned:
            raise ValueError(f"{sorted(scanned)} are for world='scanned'")
        if self.world == "procedural":
            fixed = {"scene", "path_start", "stationary_seconds"} & self.model_fields_set
            if fixed:
                raise ValueError(f"{sorted(fixed)} are for fixed scenes, not procedural worlds")
            if "seconds" in self.model_fields_set and self.seconds < PROCEDURAL_MIN_SECONDS:
                raise ValueError(f"procedural sequences need seconds >= {PROCEDURAL_MIN_SECONDS}")
            if self.columns is not None and "lidar" in self.model_fields_set:
                get_model(self.lidar, self.columns)
            return self
        if self.rooms is not None or self.people is not None:
            raise ValueError("rooms and people are for world='procedural'")
        minimum = 2 * (self.stationary_seconds + 0.1) + 1.0
        if self.seconds < minimum:
            raise ValueError(
                f"seconds must be >= {minimum:g} (two stationary periods of "
                f"{self.stationary_seconds:g} s and some motion)"
            )
        if self.columns is not None:
            get_model(self.lidar, self.columns)  # raises on unsupported columns
        return self

    def _check_scanned(self) -> None:
        if self.scan_map is None:
            raise ValueError("world='scanned' needs scan_map (a point cloud file)")
        other = ({"scene", "rooms", "people"} | TLS_FIELDS) & self.model_fields_set
        if other:
            raise ValueError(
                f"{sorted(other)} are not for world='scanned' (its map is the real points, "
                "voxelised at scan_map_voxel)"
            )

    # effective values -----------------------------------------------------------------------
    @property
    def start_ns(self) -> int:
        return round(self.start_time * 1e9)

    def effective_noise(self) -> dict:
        z = self.noiseless
        return {
            "range_noise": 0.0 if z else self.range_noise,
            "dropout": 0.0 if z else self.dropout,
            "acc_noise_density": 0.0 if z else self.acc_noise_density,
            "acc_bias_rw": 0.0 if z else self.acc_bias_rw,
            "gyro_noise_density": 0.0 if z else self.gyro_noise_density,
            "gyro_bias_rw": 0.0 if z else self.gyro_bias_rw,
            "acc_bias_sigma": 0.0 if z else self.acc_bias_sigma,
            "gyro_bias_sigma": 0.0 if z else self.gyro_bias_sigma,
            "map_noise": 0.0 if z else self.map_noise,
        }
