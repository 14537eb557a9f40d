"""``biofilm-jax fit``: one clear line for a bad --param, an unreachable target, bad numbers."""

import pytest

from biofilm_jax.cli import main


@pytest.mark.parametrize("argv, message", [
    (["--param", "Sigma", "--target-onset-h", "3"], "--param 'Sigma' is not a fittable parameter"),
    (["--target-onset-h", "30", "--horizon-h", "4"], "target onset 30 h is unreachable within the horizon"),
    (["--target-onset-h", "-2"], "must be a positive number of hours"),
    (["--target-onset-h", "3", "--seeds", "1"], "--seeds must be at least 2"),
    (["--target-onset-h", "3", "--sigma", "0"], "--sigma must be positive"),
])
def test_bad_input_is_one_line_and_exit_status_2(argv, message, capsys):
    assert main(["fit", "configs/default.toml", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("biofilm-jax fit: error: ") and message in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
