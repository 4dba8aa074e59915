"""The front end in a second process gives bit for bit the steps of the front end in line."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from paloc.engine.config_loader import load_config
from paloc.engine.inputs import open_inputs
from paloc.engine.odometry import KissOdometry
from paloc.engine.pipeline import run
from paloc.errors import PalocError


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    from paloc.sim.simulate import SimConfig, simulate_sequence

    out = tmp_path_factory.mktemp("sim") / "mcr"
    simulate_sequence(
        SimConfig(scene="mcr", platform="handheld", lidar="vlp16", seconds=8, seed=4), out
    )
    return out


def _inline(inputs) -> KissOdometry:
    cfg = inputs.cfg
    return KissOdometry(
        cfg.odometry,
        inputs.T_imu_lidar,
        cfg.input.min_range,
        cfg.input.max_range,
        inputs.imu,
        cfg.input.max_points,
        cfg.input.min_points,
    )


def _drive(odometry: KissOdometry, inputs, resets: set[int]) -> list:
    """Every frame's step, with the back end's feedback and restarts after ``resets``."""
    steps = []
    for k, (_, _, make_step) in enumerate(odometry.frames(inputs.reader, None, None)):
        step = make_step()
        steps.append((step.stamp, step.T, step.points))
        odometry.set_velocity(np.array([0.3, 0.01 * k, 0.0]))
        if k in resets:
            odometry.reset()
    return steps


def test_the_process_steps_equal_the_inline_steps_through_restarts(seq):
    cfg = load_config(None, "vlp16")
    with open_inputs(seq / "sequence.bag", seq / "map.pcd", cfg) as inputs:
        assert inputs.front_end is not None
        # restarts one after the other and while the child is sweeps ahead
        resets = {5, 6, 20, 21, 22, 40}
        ahead = _drive(inputs.odometry(), inputs, resets)
        assert not inputs.front_end.in_use  # handed back at the end of the pass
        inline = _drive(_inline(inputs), inputs, resets)
        again = _drive(inputs.odometry(), inputs, set())  # a second pass: a fresh local map
    assert len(ahead) == len(inline) > 60
    for (ta, Ta, pa), (ti, Ti, pi) in zip(ahead, inline, strict=True):
        assert ta == ti
        assert np.array_equal(Ta, Ti)
        assert np.array_equal(pa, pi)
    # without the restarts the poses differ: the restarts above did take effect
    assert not np.array_equal(again[30][1], ahead[30][1])


def test_a_second_pass_while_the_process_is_in_use_runs_in_line(seq):
    cfg = load_config(None, "vlp16")
    with open_inputs(seq / "sequence.bag", seq / "map.pcd", cfg) as inputs:
        first = inputs.odometry()
        second = inputs.odometry()
        assert first.runner is inputs.front_end
        assert second.runner is not inputs.front_end
        first.close()
        assert inputs.odometry().runner is inputs.front_end


def test_a_front_end_process_that_dies_is_a_one_line_error(seq):
    cfg = load_config(None, "vlp16")
    with open_inputs(seq / "sequence.bag", seq / "map.pcd", cfg) as inputs:
        odometry = inputs.odometry()
        inputs.front_end.proc.kill()
        inputs.front_end.proc.wait()
        with pytest.raises(PalocError, match="front-end process stopped"):
            for _, _, make_step in odometry.frames(inputs.reader, None, None):
                make_step()


@pytest.mark.slow
def test_a_run_with_the_front_end_in_a_process_writes_the_same_files(seq, tmp_path):
    digests = []
    names = ("trajectory.tum", "odometry.tum", "covariance.npy", "map.pcd")  # map: the child's
    for parallel in (True, False):
        cfg = load_config(None, "vlp16", {"odometry": {"parallel": parallel}})
        out = tmp_path / f"parallel-{parallel}"
        result = run(seq / "sequence.bag", seq / "map.pcd", out, cfg)
        assert result.run_info["status"] == "finished"
        digests.append({n: hashlib.sha256((out / n).read_bytes()).hexdigest() for n in names})
    assert digests[0] == digests[1]


def test_a_front_end_process_that_cannot_start_leaves_the_front_end_in_line(seq, monkeypatch):
    import paloc.engine.front_end_process as fep

    monkeypatch.setattr(fep.sys, "executable", "/bin/false")  # exits at once, says nothing
    cfg = load_config(None, "vlp16")
    with open_inputs(seq / "sequence.bag", seq / "map.pcd", cfg) as inputs:
        odometry = inputs.odometry()
        assert inputs.front_end is None
        assert odometry.runner is not None
        steps = [make_step() for _, _, make_step in odometry.frames(inputs.reader, None, None)]
    assert len(steps) > 60
