"""The engine configuration refuses what can never work before any computation starts:
non-finite numbers, values outside their physical range, and presets that are not names
from the preset catalogue (a path would read any YAML file on the machine)."""

from __future__ import annotations

import math

import pytest

from paloc.engine.config import EngineConfig, list_presets, load_config, parse_overrides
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
