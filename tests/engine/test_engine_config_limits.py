"""The engine configuration refuses what can never work before any computation starts:
non-finite numbers, values outside their physical range, and presets that are not names
from the preset catalogue (a path would read any YAML file on the machine)."""

from __future__ import annotations

import math

import pytest

from paloc.engine.config import EngineConfig
from paloc.engine.config_loader import list_presets, load_config, parse_overrides
from paloc.errors import ConfigError


@pytest.mark.parametrize("preset", list_presets())
def test_every_catalogue_preset_is_within_range(preset: str) -> None:
    assert load_config(preset=preset).preset == preset


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"odometry": {"voxel_size": math.inf}}, "odometry.voxel_size"),
        ({"map_factor": {"map_voxel": math.nan}}, "map_factor.map_voxel"),
        (
            {
                "input": {
                    "T_imu_lidar": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, math.nan], [0, 0, 0, 1]]
                }
            },
            "input.T_imu_lidar",
        ),
        ({"num_threads": -1}, "num_threads"),
        ({"num_threads": 0}, "num_threads"),
        ({"odometry": {"voxel_size": 0}}, "odometry.voxel_size"),
        ({"map_factor": {"min_fitness": 1.5}}, "map_factor.min_fitness"),
        ({"imu": {"gravity": -9.81}}, "imu.gravity"),
        ({"output": {"map_voxel": 1e-9}}, "output.map_voxel"),
    ],
)
def test_non_finite_and_out_of_range_values_name_the_field(overrides: dict, field: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(overrides=overrides)
    assert caught.value.field.startswith(field), caught.value
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(
    "preset",
    ["../../../docker/compose", "/etc/hostname", "../presets/vlp16", "vlp16.yaml", "VLP16"],
)
def test_presets_only_by_catalogue_name(preset: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(preset=preset)
    assert caught.value.field == "preset"
    assert "services" not in str(caught.value)  # nothing of the file is read or echoed


def test_defaults_are_valid() -> None:
    assert EngineConfig().num_threads >= 1


def test_command_line_overrides_nest_and_parse_json_values() -> None:
    items = ["odometry.icp_convergence=1e-3", "input.stop=5.5", "preset=vlp16", "imu.enabled=false"]
    assert parse_overrides(items) == {
        "odometry": {"icp_convergence": 1e-3},
        "input": {"stop": 5.5},
        "preset": "vlp16",
        "imu": {"enabled": False},
    }
    with pytest.raises(ConfigError) as caught:
        parse_overrides(["odometry.voxel_size"])
    assert caught.value.field == "--set" and "KEY=VALUE" in str(caught.value)


def _matrix(rotation: list[list[float]], scale: float = 1.0) -> list[list[float]]:
    return [[scale * v for v in row] + [0.1 * i] for i, row in enumerate(rotation)] + [
        [0.0, 0.0, 0.0, 1.0]
    ]


IDENTITY3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


@pytest.mark.parametrize(
    ("matrix", "why"),
    [
        (_matrix(IDENTITY3, 1000.0), "not orthonormal"),  # mm for m: held a worker 7 minutes
        (_matrix(IDENTITY3, 1.0 + 1e-5), "not orthonormal"),
        ([[0.0] * 4 for _ in range(4)], "all zero"),
        (_matrix([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "determinant"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "last row"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "4x4"),
        ([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0, 1]], "4x4"),
    ],
)
def test_extrinsic_must_be_rigid(matrix: list[list[float]], why: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(overrides={"input": {"T_imu_lidar": matrix}})
    assert caught.value.field == "input.T_imu_lidar", caught.value
    assert why in str(caught.value) and "\n" not in str(caught.value)


def test_a_rigid_extrinsic_within_the_tolerance_is_accepted() -> None:
    c, s = math.cos(0.3), math.sin(0.3)
    rotation = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0 + 4e-7]]
    config = load_config(overrides={"input": {"T_imu_lidar": _matrix(rotation)}})
    assert config.input.T_imu_lidar is not None


@pytest.mark.parametrize(("start", "stop"), [(5.0, 5.0), (10.0, 2.0)])
def test_start_must_be_before_stop(start: float, stop: float) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(overrides={"input": {"start": start, "stop": stop}})
    assert caught.value.field == "input.stop" and "input.start" in str(caught.value)
    assert load_config(overrides={"input": {"start": 1.0, "stop": 2.0}}).input.stop == 2.0


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"init": {"grid_step": 0.01}}, "init.grid_step"),
        ({"init": {"yaw_steps": 100_000}}, "init.yaw_steps"),
        ({"init": {"probe_points": 10**6}}, "init.probe_points"),
        ({"init": {"yaw_steps": 360, "probe_points": 4096}}, "init"),  # the product
        ({"init": {"aligned_hypotheses": 10**6}}, "init.aligned_hypotheses"),
        ({"init": {"max_hypotheses_refined": 10**5}}, "init.max_hypotheses_refined"),
        ({"init": {"coarse_voxel": 0.001}}, "init.coarse_voxel"),
        ({"init": {"slide_step": 1e-6}}, "init.slide_step"),
        ({"init": {"floor_bin": 1e-6}}, "init.floor_bin"),
        ({"init": {"confirm_tries": 10**6}}, "init.confirm_tries"),
        ({"init": {"fallback_heights": [1.0, 1e9]}}, "init.fallback_heights"),
        ({"odometry": {"icp_max_iterations": 10**6}}, "odometry.icp_max_iterations"),
        ({"odometry": {"max_points_per_voxel": 10**4}}, "odometry.max_points_per_voxel"),
        ({"map_factor": {"max_iterations": 10**4}}, "map_factor.max_iterations"),
        ({"map_factor": {"map_voxel": 0.001}}, "map_factor.map_voxel"),
        ({"map_factor": {"max_points": 10**8}}, "map_factor.max_points"),
        ({"graph": {"batch_max_iterations": 10**5}}, "graph.batch_max_iterations"),
        ({"quality": {"check_points": 10**7}}, "quality.check_points"),
        ({"output": {"map_voxel": 0.001}}, "output.map_voxel"),
        ({"output": {"max_points_per_frame": 10**8}}, "output.max_points_per_frame"),
        ({"output": {"scan_points": 10**7}}, "output.scan_points"),
        ({"input": {"max_points": 10**8}}, "input.max_points"),
        ({"input": {"stop": 1e300}}, "input.stop"),
        ({"num_threads": 10_000}, "num_threads"),
    ],
)
def test_what_drives_memory_or_loop_counts_is_bounded(overrides: dict, field: str) -> None:
    with pytest.raises(ConfigError) as caught:
        load_config(overrides=overrides)
    assert caught.value.field.startswith(field), caught.value
    assert "\n" not in str(caught.value)
