"""The ``params``, ``run``, ``resume`` and ``bench`` commands: what they print, what they
write, and one clear line (no traceback) for each kind of bad input."""

import json

import numpy as np
import pytest

from biofilm_jax.cli import main
from biofilm_jax.io import RunFile
from biofilm_jax.params import default_params

TINY = ["--set", "run.t_end_h=0.5", "--set", "run.frame_interval_min=10", "--set", "run.dtype=float64",
        "--quiet"]


def test_params_json_is_the_seeds(capsys):
    """``params --json`` prints the resolved parameters: the seed's (params.default_params)."""
    assert main(["params", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    p = default_params("quasi3d")
    for key in ("R", "l0", "E0", "Sigma0", "eta0", "eta1"):
        assert d[key] == pytest.approx(float(getattr(p, key)), rel=1e-12)
    assert d["mode"] == "quasi3d"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "tiny.h5"
    rc = main(["run", "configs/small.toml", "--out", str(out), *TINY])
    return rc, out


def test_run_writes_a_run_file_and_prints_its_summary(tiny_run, capsys):
    rc, out = tiny_run
    assert rc == 0
    rf = RunFile(out)
    assert rf.n_frames == 1 + 3  # t = 0 and every 10 min to 30 min
    assert rf.times[-1] == pytest.approx(1800.0)


def test_resume_continues_the_same_file_bit_for_bit(tiny_run, tmp_path):
    """``resume --t-end-h`` extends a finished run; the frames it adds equal those of one
    uninterrupted run to the same end (checkpoints resume bit for bit)."""
    _, out = tiny_run
    import shutil

    cont = tmp_path / "cont.h5"
    shutil.copy(out, cont)
    assert main(["resume", str(cont), "--t-end-h", "0.6667", "--quiet"]) == 0
    once = tmp_path / "once.h5"
    assert main(["run", "configs/small.toml", "--out", str(once), *TINY, "--set", "run.t_end_h=0.6667"]) == 0
    a, b = RunFile(cont), RunFile(once)
    assert a.n_frames == b.n_frames == 5
    for k in ("r", "n", "l", "id"):
        assert np.array_equal(a.frame(-1)[k], b.frame(-1)[k])


@pytest.mark.parametrize("argv, expected", [
    (["resume", "no/such/run.h5"], "no/such/run.h5"),
    (["run", "no/such/config.toml"], "no/such/config.toml"),
    (["run", "configs/small.toml", "--set", "run.dt_s=-1"], "run.dt_s"),
    (["run", "configs/small.toml", "--set", "run.nonsense=1"], "nonsense"),
    (["params", "configs/small.toml", "--bogus"], None),  # argparse's own usage error
])
def test_bad_input_gets_one_line(argv, expected, capsys):
    if expected is None:
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        return
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("biofilm-jax: error:") and "\n" not in err and expected in err
    assert "Traceback" not in err


def test_resume_of_a_file_that_is_not_hdf5_is_one_line(tmp_path, capsys):
    bad = tmp_path / "notes.h5"
    bad.write_text("not an HDF5 file")
    assert main(["resume", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("biofilm-jax: error:") and "\n" not in err and str(bad) in err


def test_a_step_too_large_stops_with_one_line_and_keeps_the_file(tmp_path, capsys):
    """Explicit Euler at dt = 2 s in full 3D is unstable (τ_z = η0/(3E0) = 22.5 ms):
    the run stops with the step-size guard's message, exit status 1, and the file
    keeps the frames before."""
    out = tmp_path / "bad.h5"
    rc = main(["run", "configs/full3d.toml", "--out", str(out), "--set", "run.scheme=euler",
               "--set", "run.dt_s=2", "--set", "run.t_end_min=30", "--quiet"])
    assert rc == 1
    err = capsys.readouterr().err.strip()
    assert "reduce run.dt_s" in err and "holds every frame before" in err and "\n" not in err
    assert RunFile(out).n_frames >= 1


def test_bench_prints_rows(capsys):
    assert main(["bench", "--sizes", "30", "--dtypes", "float32", "--schemes", "euler", "--steps", "2",
                 "--repeats", "1", "--warmup", "3", "--json"]) == 0
    out = capsys.readouterr().out
    rows = json.loads(out[out.rindex("\n[") + 1:])
    assert rows[0]["scheme"] == "euler" and rows[0]["ms_per_step"] > 0 and rows[0]["cells"] > 20
    assert rows[0]["dt"] <= 2.0 and rows[0]["capacity"] >= rows[0]["cells"]


def test_bench_on_a_missing_gpu_is_one_line():
    """``bench --device gpu`` where JAX finds no GPU: exit 2 and one line naming the extra
    (in a subprocess: choosing a JAX platform is process-wide)."""
    import subprocess
    import sys

    probe = subprocess.run([sys.executable, "-c", "import jax; jax.devices('gpu')"], capture_output=True)
    if probe.returncode == 0:
        pytest.skip("a GPU is present")
    p = subprocess.run([sys.executable, "-c", "import sys; from biofilm_jax.cli import main; "
                        "sys.exit(main(['bench', '--device', 'gpu', '--sizes', '30']))"], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "--device gpu is not available" in lines[0] and "[cuda]" in lines[0]
