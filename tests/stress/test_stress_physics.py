"""The extreme-physics table's runner (benchmarks/stress.py --physics): its configs and options.

The runs themselves are minutes each (docs/stress.md lists them); here only what builds
them, which needs no JAX run.
"""

import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import stress  # noqa: E402


@pytest.mark.parametrize("mode, dt0", [("quasi3d", 2.0), ("full3d", 0.2)])
def test_a_physics_config_has_whole_frames_of_the_given_steps(mode, dt0):
    """dt = the mode's config dt (default.toml 2 s, full3d.toml 0.2 s) × the factor; a frame
    is ``steps`` steps and t_end a whole number of frames (one compiled chunk length): at
    dt = 1e-3 s, 10,000 steps a frame = 10 s, and 10 min = 60 frames."""
    cfg = stress.physics_config(stress.PHYSICS_CASES["R = 2 um"], mode, "euler", 1e-3 / dt0, 1 / 6, steps=10_000)
    assert cfg.run.dt == pytest.approx(1e-3)
    assert cfg.run.frame_interval == pytest.approx(10.0)
    assert cfg.run.t_end == pytest.approx(600.0)
    assert float(cfg.params.R) == pytest.approx(2.0) and cfg.mode == mode and cfg.run.scheme == "euler"


def test_an_unknown_case_is_one_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        stress.main(["--physics", "--cases", "R = 2 um;R = 9 um"])
    assert e.value.code == 2
    assert "--cases: unknown ['R = 9 um']" in capsys.readouterr().err
