"""``ScoreParams``: the API's evaluation choices, of the types of the ``paloc.eval`` options
they set, with the request and stored JSON of docs/api.md."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from paloc.eval.options import Align, DeltaUnit, MapEvalOptions, TrajectoryEvalOptions
from paloc_server.services.scoring import ScoreParams

# choice -> the option of paloc.eval it sets, when the API takes the option's own type
# (t_offset is bounded, rpe_delta is one of rpe_deltas)
SAME_TYPE = {
    "align": TrajectoryEvalOptions.model_fields["align"],
    "n_align": TrajectoryEvalOptions.model_fields["n_align"],
    "t_max_diff": TrajectoryEvalOptions.model_fields["t_max_diff"],
    "rpe_unit": TrajectoryEvalOptions.model_fields["rpe_unit"],
    "map_voxel": MapEvalOptions.model_fields["voxel"],
    "map_icp": MapEvalOptions.model_fields["icp"],
}

DEFAULTS = {
    "format": "auto",
    "align": "se3",
    "n_align": None,
    "t_max_diff": 0.02,
    "t_offset": 0.0,
    "rpe_delta": 1.0,
    "rpe_unit": "f",
    "map_voxel": 0.1,
    "map_icp": False,
    "frames": "certified",
}


def test_defaults_are_the_documented_json() -> None:
    assert ScoreParams().model_dump(mode="json") == DEFAULTS
    assert list(ScoreParams.model_fields) == list(DEFAULTS)


def test_every_choice_takes_the_type_of_its_option() -> None:
    for name, field in SAME_TYPE.items():
        assert ScoreParams.model_fields[name].annotation == field.annotation, name
    assert ScoreParams.model_fields["align"].annotation is Align
    assert ScoreParams.model_fields["rpe_unit"].annotation is DeltaUnit


def test_choices_build_the_evaluator_options() -> None:
    params = ScoreParams.model_validate_json(
        '{"align": "sim3", "n_align": 5, "t_offset": "auto", "rpe_delta": 2, "rpe_unit": "m",'
        ' "map_icp": true}'
    )
    trajectory = params.trajectory_options()
    assert (trajectory.align, trajectory.n_align, trajectory.t_offset) == ("sim3", 5, "auto")
    assert (trajectory.rpe_deltas, trajectory.rpe_unit) == ((2.0,), "m")
    assert trajectory.t_max_diff == 0.02
    assert params.map_options().icp is True
    assert ScoreParams.model_validate(params.model_dump(mode="json")) == params


@pytest.mark.parametrize(
    "body",
    [
        '{"map_voxel": 1e-9}',
        '{"align": "posyaw"}',
        '{"rpe_delta": Infinity}',
        '{"n_align": true}',
        '{"n_align": 2}',
        '{"t_offset": 4000}',
        '{"map_icp": 1}',
        '{"sync": "interpolate"}',
    ],
)
def test_out_of_range_and_unknown_choices_are_refused(body: str) -> None:
    with pytest.raises(ValidationError):
        ScoreParams.model_validate_json(body)
