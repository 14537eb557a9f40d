"""Issue 16, part 1: random configs either load or stop with one line naming the key.

Hypothesis draws TOML configs — right and wrong keys, units missing, NaN/inf, zero and
negative, huge and tiny values, wrong types, unknown sections, duplicates, conflicting
keys — through the loaders and ``biofilm-jax params`` (no JAX: fast); the short runs of
those that load are in benchmarks/stress.py (and one test below, slow).  The cases that
were tracebacks before issue 16 are kept as plain tests.
"""

import math
import os
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from biofilm_jax.config import load_config, load_continuum_config
from biofilm_jax.errors import ConfigError

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks"))
import stress  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

hostile = st.sampled_from(stress.HOSTILE)
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70), hostile)
values = st.one_of(numbers, st.booleans(), st.text(max_size=5), st.lists(st.integers(0, 3), max_size=2))


@st.composite
def tomls(draw):
    """A config's TOML text: sections of known (and unknown) keys with any values."""
    lines = []
    for sec, keys in stress.KEYS.items():
        if draw(st.booleans()):
            lines.append(f"[{sec}]")
            for key in draw(st.lists(st.sampled_from(keys), max_size=4, unique=True)):
                good = stress.GOOD.get(key)
                v = draw(st.sampled_from(good) if good and draw(st.booleans()) else values)
                lines.append(f"{key} = {stress._toml_value(v)}")
    if draw(st.integers(0, 9)) == 0:
        lines.append(draw(st.sampled_from(["[extra]", "run = 3", "[run]\nx = 1\n[run]", "a = ", "= 1"])))
    return "\n".join(lines) + "\n"


def _toml_file(tmp_path, text: str) -> str:
    """The config text written to a file; its path."""
    path = str(tmp_path / "c.toml")
    with open(path, "w") as f:
        f.write(text)
    return path


def _assert_clean(e: Exception, text: str, path: str, extra=()):
    msg = str(e)
    assert "\n" not in msg, msg
    assert stress.names_a_key(msg, stress.config_names(text, path) + list(extra)), (msg, text)


@SETTINGS
@given(text=tomls())
def test_random_configs_load_or_name_the_key(tmp_path, text):
    path = _toml_file(tmp_path, text)
    try:
        cfg = load_config(path)
    except ConfigError as e:
        _assert_clean(e, text, path)
        return
    d = cfg.params.to_dict()
    assert all(math.isfinite(v) for v in d.values()), d          # no NaN gets through
    assert cfg.run.t_end / cfg.run.dt <= 1e10 and cfg.run.frame_interval >= cfg.run.dt


@SETTINGS
@given(text=tomls())
def test_params_command_prints_one_line_or_a_finite_table(tmp_path, text):
    path = _toml_file(tmp_path, text)
    rc, out, err = stress.cli(["params", path])
    assert stress.classify(rc, out, err, names=stress.config_names(text, path)) in ("ran", "clean"), (rc, err, text)


CONTINUUM_KEYS = ["units", "alpha", "beta", "xi", "lambda", "eta", "rho0", "rho_t", "drag", "geometry",
                  "vertical_transport", "alpha_per_h", "beta_per_h", "lambda_pN_per_um", "eta_Pa_s", "gamma"]
NUMERICS_KEYS = ["dx", "t_final", "cfl", "initial_radius", "initial_density", "length", "n_frames", "solver",
                 "switch_width", "dx_um", "t_final_h", "length_um", "steps"]
GOOD_CONTINUUM = {"units": ["nondimensional", "dimensional"], "alpha": [1.0], "beta": [2.5], "xi": [0.5],
                  "rho_t": [1.5], "dx": [0.05], "t_final": [40.0], "length": [44.0], "drag": ["horizontal"]}


@st.composite
def continuum_tomls(draw):
    lines = ["[continuum]"] if draw(st.integers(0, 9)) else []
    for keys, head in ((CONTINUUM_KEYS, None), (NUMERICS_KEYS, "[continuum.numerics]")):
        if head and draw(st.booleans()):
            lines.append(head)
        for key in draw(st.lists(st.sampled_from(keys), max_size=6, unique=True)):
            good = GOOD_CONTINUUM.get(key)
            v = draw(st.sampled_from(good) if good and draw(st.booleans()) else values)
            lines.append(f"{key} = {stress._toml_value(v)}")
    return "\n".join(lines) + "\n"


@SETTINGS
@given(text=continuum_tomls())
def test_random_continuum_configs_load_or_name_the_key(tmp_path, text):
    path = _toml_file(tmp_path, text)
    try:
        load_continuum_config(path)
    except ConfigError as e:
        _assert_clean(e, text, path, ["[continuum]"])


# -- the cases that were tracebacks before issue 16 (each one line now) -----------------------
FORMER_TRACEBACKS = {
    "run.t_end_h=1e305": "must be <",                      # OverflowError: infinity to integer
    "run.seed=99999999999999999999": "must be an integer in",  # OverflowError: too large for C long
    "init.n_cells=1000000000": "must be an integer in",    # tried to build 1e9 founders
    "run.capacity=100000000000": "must be an integer in",
    "run.dt_s=1e-300": "a frame may hold at most",       # 1e302 steps per chunk: never ends
    "params.R_um=1e300": "must be in [0.001, 1000]",       # OverflowError (34, out of range)
    "params.R_um=1e-300": "must be in [0.001, 1000]",      # ZeroDivisionError
    "params.l0_um=1e-300": "must be in [0.001, 1000]",
    "params.E0_Pa=1e308": "not a finite number",           # ValueError: r contains non-finite values
    "init.spacing_um=1e300": "must be <=",
    "run.skin_um=1e300": "must be <=",
}


@pytest.mark.parametrize("override", sorted(FORMER_TRACEBACKS))
def test_former_tracebacks_are_one_line(override):
    with pytest.raises(ConfigError) as ei:
        load_config(stress.SMALL, [override])
    msg = str(ei.value)
    assert "\n" not in msg and FORMER_TRACEBACKS[override] in msg, msg
    assert override.split("=")[0].split(".")[1].split("_")[0] in msg, msg   # names the key


def test_top_level_value_where_a_section_belongs(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("run = 3\n")
    rc, out, err = stress.cli(["params", str(path), ])
    assert rc == 2 and stress.ERROR_LINE.match(err.strip()) and "[run]" in err, err
    rc, out, err = stress.cli(["run", str(path), "--set", "run.dt_s=1", "--out", str(tmp_path / "x.h5")])
    assert rc == 2 and stress.ERROR_LINE.match(err.strip()), err


@pytest.mark.slow
def test_random_configs_run_short_or_stop_cleanly(tmp_path):
    """The run stage of the stress script on 40 random configs (a worker process)."""
    import random

    w = stress.Worker(limit=300)
    rng, ran = random.Random(3), 0
    try:
        for _ in range(40):
            text = stress.random_toml(rng)
            try:
                (tmp_path / "c.toml").write_text(text)
                load_config(str(tmp_path / "c.toml"))
            except ConfigError:
                continue
            res = w.ask({"what": "run", "text": text, "k": rng.choice([1, 10])})
            assert res["outcome"] in ("ran", "clean"), (res, text)
            assert res.get("lost", 0) == 0
            ran += res["outcome"] == "ran"
    finally:
        w.close()
    assert ran > 0
