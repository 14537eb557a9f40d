"""Configs (the model's sections and [continuum]): defaults, units, conversions, and
one-line errors naming key, value and range."""

import json
import math
import subprocess
import sys

import pytest

from biofilm_jax.cli import main
from biofilm_jax.config import (
    ConfigError,
    load_config,
    load_continuum_config,
    parse_config,
    parse_continuum_config,
    validate_params,
)
from biofilm_jax.params import default_params, delta0_from_sigma0, sigma0_from_delta0


def test_defaults_are_the_seeds():
    d = load_config(None).params.to_dict()
    E0 = 450 / (2 - 2 * 0.49**2)  # Y/(2 − 2ν²)
    assert d["E0"] == pytest.approx(E0, rel=1e-14) and d["E_surface"] == d["E0"]
    assert d["R"] == 0.8 and d["l0"] == 1.0 and d["l_div"] == pytest.approx(3.6)
    assert d["delta0"] == pytest.approx(0.04 * 0.8, rel=1e-12)
    # S13 inverted by hand: Σ0 = 4 E0 δ0^{3/2} R^{-1/2}
    assert d["Sigma0"] == pytest.approx(4 * E0 * 0.032**1.5 / math.sqrt(0.8), rel=1e-12)
    # S5 inverted by hand: α = ln((10R + 6ℓ0)/(4R + 3ℓ0)) / 2100 s
    assert d["alpha_mean"] == pytest.approx(math.log(14 / 6.2) / 2100, rel=1e-12)
    assert d["alpha_sd"] == pytest.approx(0.2 * d["alpha_mean"], rel=1e-12)
    assert d["t_double"] == pytest.approx(2100, rel=1e-12)
    assert d["eta1"] == 2e5 and d["eta0"] == 2000.0  # quasi-3D: η0 = 1e-2 η1
    assert load_config(None).mode == "quasi3d"
    assert parse_config({"model": {"mode": "full3d"}}).params.to_dict()["eta0"] == 20.0


def test_units_convert_once():
    c = parse_config({"params": {"R_nm": 700, "t_double_h": 1.0, "eta1_Pa_s": 1e5,
                                 "eta0_over_eta1": 1e-3, "delta0_um": 0.02, "E0_Pa": 300.0}})
    d = c.params.to_dict()
    assert d["R"] == pytest.approx(0.7) and d["t_double"] == pytest.approx(3600)
    assert d["eta0"] == pytest.approx(100.0) and d["delta0"] == pytest.approx(0.02)
    c = parse_config({"params": {"Sigma0_mN_per_m": 0.01}})
    assert c.params.to_dict()["Sigma0"] == pytest.approx(10.0)  # 1 mN/m = 10³ pN/μm


def test_sigma0_delta0_round_trip():
    for delta0 in (0.001, 0.032, 0.3):
        s = sigma0_from_delta0(delta0, 0.8, 296.0)
        assert delta0_from_sigma0(s, 0.8, 296.0) == pytest.approx(delta0, rel=1e-13)


@pytest.mark.parametrize("table,pattern", [
    ({"params": {"R": 0.8}}, r"params.R = 0.8 has no unit: write one of R_um"),
    ({"params": {"R_um": -0.8}}, r"params.R_um = -0.8 is not allowed: must be > 0 μm"),
    ({"params": {"l0_um": 0}}, r"params.l0_um = 0 is not allowed: must be > 0 μm"),
    ({"params": {"E0_Pa": -1}}, r"params.E0_Pa = -1 is not allowed: must be > 0 Pa"),
    ({"params": {"eta0_Pa_s": 0}}, r"params.eta0_Pa_s = 0 is not allowed: must be > 0"),
    ({"params": {"eta1_Pa_s": -5}}, r"params.eta1_Pa_s = -5 is not allowed"),
    ({"params": {"delta0_over_R": 1.0}}, r"params.delta0_over_R = 1 is not allowed: must be in \[0, 1\)"),
    ({"params": {"delta0_um": 0.9}}, r"params.delta0_um = 0.9 is not allowed: must be in \[0, R\)"),
    ({"params": {"Sigma0_pN_per_um": 1e4}}, r"params.Sigma0_pN_per_um = 10000 is not allowed: it gives δ0"),
    ({"params": {"R_furlong": 1}}, r"unknown unit 'furlong' for R"),
    ({"params": {"colour_um": 1}}, r"params.colour_um: unknown key"),
    ({"params": {"t_double_min": 35, "alpha_mean_per_h": 1}}, r"give only one of"),
    ({"params": {"nu": 0.7}}, r"params.nu = 0.7 is not allowed: must be in \(-1, 0.5\]"),
    ({"params": {"R_um": "big"}}, r"params.R_um = 'big' is not allowed: must be a number"),
    ({"model": {"mode": "2d"}}, r"model.mode = '2d' is not allowed"),
    ({"physics": {}}, r"unknown section \[physics\]"),
])
def test_bad_input_one_line(table, pattern):
    with pytest.raises(ConfigError, match=pattern) as e:
        parse_config(table)
    assert "\n" not in str(e.value)


def test_validate_params_names_field():
    p = default_params("full3d").replace(eta1=-1.0)
    with pytest.raises(ConfigError, match=r"params.eta1 = -1 is not allowed"):
        validate_params(p)


def test_cli_params_json(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[model]\nmode = "full3d"\n[params]\ndelta0_over_R = 0.05\n')
    assert main(["params", str(cfg), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for k in ("R", "l0", "E0", "E_surface", "Sigma0", "delta0", "alpha_mean", "alpha_sd",
              "l_div", "t_double", "eta0", "eta1"):
        assert isinstance(d[k], float)
    assert d["delta0"] == pytest.approx(0.04) and d["eta0"] == 20.0
    assert main(["params"]) == 0
    assert "rest penetration" in capsys.readouterr().out


def test_cli_bad_config_exit_code(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[params]\nR_um = -1\n")
    assert main(["params", str(cfg)]) == 2
    assert "params.R_um = -1 is not allowed" in capsys.readouterr().err


def test_help_is_fast_and_does_not_import_jax():
    code = ("import sys; from biofilm_jax.cli import build_parser; build_parser(); "
            "print('jax_md' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------- [continuum]


def test_shipped_continuum_configs_load():
    from biofilm_jax.models import continuum as C

    iso = load_continuum_config("configs/continuum_isobaric.toml")
    non = load_continuum_config("configs/continuum_nonisobaric.toml")
    assert C.regime(iso.params.alpha, iso.params.beta, iso.params.xi) == "isobaric"
    assert C.regime(non.params.alpha, non.params.beta, non.params.xi) == "non-isobaric"
    assert float(iso.params.rho_t) == 1.5 and float(iso.params.xi) == 0.5
    assert float(non.params.beta) == 1.25


def test_dimensional_continuum_config_units():
    """Seed's fitted values converted once: α = 1.4/h, λ/η₂D = 360 pN/μm / (1e5 Pa·s/1 μm).

    The dimensional front speed equals the nondimensional one (β/α = 2.5/1.4) times
    √(αD) with α in 1/h and D = λℓ_η/η in μm²/h.
    """
    from biofilm_jax.models import continuum as C

    cfg = load_continuum_config("configs/continuum_dimensional.toml")
    assert float(cfg.params.alpha) == pytest.approx(1.4 / 3600, rel=1e-14)
    assert float(cfg.params.D) == pytest.approx(360.0 / 1e5, rel=1e-14)   # μm²/s
    c_dim = float(C.travelling_front(cfg.params)["c_star"]) * 3600       # μm/h
    c_nd = float(C.travelling_front(C.make_params(beta=2.5 / 1.4))["c_star"])
    assert c_dim == pytest.approx(c_nd * math.sqrt(1.4 * 360 / 1e5 * 3600), rel=1e-8)


@pytest.mark.parametrize("text, key", [
    ("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 1.5\ngamma = 1\n", "continuum.gamma"),
    ("[continuum]\nbeta = -2.5\nxi = 0.5\nrho_t = 1.5\n", "continuum.beta = -2.5"),
    ("[continuum]\nxi = 0.5\nrho_t = 1.5\n", "continuum.beta is missing"),
    ("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 0.9\n", "continuum.rho_t = 0.9"),
    ("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 1.5\ndrag = 'x'\n", "continuum.drag"),
    ("[continuum]\nbeta = 2.5\nxi = 0.5\nrho_t = 1.5\n[continuum.numerics]\ndx = 0\n",
     "continuum.numerics.dx = 0"),
    ("[continuum]\nunits = 'dimensional'\nalpha = 1\n", "continuum.alpha"),
])
def test_bad_continuum_config_one_line_error(tmp_path, text, key):
    from biofilm_jax.models.continuum import ContinuumConfigError

    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ContinuumConfigError) as e:
        load_continuum_config(f)
    msg = str(e.value)
    assert key in msg and "\n" not in msg


@pytest.mark.parametrize("doc, message", [
    ({}, "continuum: missing [continuum] table"),
    ({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5}, "z": {}, "a": {}},
     "a: unknown top-level table (allowed: [continuum])"),
    ({"continuum": {"beta": True, "xi": 0.5, "rho_t": 1.5}},
     "continuum.beta = True: must be a finite number"),
    ({"continuum": {"beta": 2.5, "xi": 1.5, "rho_t": 1.5}},
     "continuum.xi = 1.5: must be in (0, 1] (vertical/horizontal footprint)"),
    ({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5, "numerics": {"switch_width": -1}}},
     "continuum.numerics.switch_width = -1: must be ≥ 0"),
    ({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5, "numerics": {"n_frames": 9.5}}},
     "continuum.numerics.n_frames = 9.5: must be an integer"),
    ({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5, "numerics": {"solver": "rk4"}}},
     "continuum.numerics.solver = 'rk4': must be one of heun, euler, tsit5"),
    ({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5,
                    "numerics": {"initial_radius": 0.01}}},
     "continuum.numerics.initial_radius = 0.01: must be ≥ dx = 0.05"),
])
def test_continuum_config_messages(doc, message):
    """The continuum sections word their errors as they always have (whole messages)."""
    from biofilm_jax.models.continuum import ContinuumConfigError

    with pytest.raises(ContinuumConfigError) as e:
        parse_continuum_config(doc)
    assert str(e.value) == message


def test_continuum_config_file_errors(tmp_path):
    from biofilm_jax.models.continuum import ContinuumConfigError

    with pytest.raises(ContinuumConfigError, match="config file '.*nope.toml': not found"):
        load_continuum_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[continuum\n")
    with pytest.raises(ContinuumConfigError, match=r"config file '.*bad.toml': invalid TOML \("):
        load_continuum_config(bad)
    with pytest.raises(ConfigError, match=r"nope.toml: no such config file"):
        load_config(tmp_path / "nope.toml")


def test_continuum_defaults_follow_numerics():
    """Keys a continuum config leaves out take `Numerics`' values (scaled by ℓ, 1/α, ρ̃0)."""
    from biofilm_jax.models.continuum import Numerics

    cfg = parse_continuum_config({"continuum": {"beta": 2.5, "xi": 0.5, "rho_t": 1.5,
                                                "alpha": 2.0, "rho0": 1.1}})
    n = cfg.numerics
    assert (n.dx, n.cfl, n.initial_radius, n.n_frames, n.solver) == (
        Numerics.dx, Numerics.cfl, Numerics.initial_radius, Numerics.n_frames, Numerics.solver)
    assert n.t_final == Numerics.t_final / 2.0 and n.length is None
    assert n.initial_density == Numerics.initial_density * 1.1
    assert float(cfg.params.switch_width) == pytest.approx(2e-3 * (1.5 - 1.1), rel=1e-12)


# ----------------------------------------------------------------------------- code units (issue 14)


def test_seed_code_config_in_code_units():
    """configs/seed_code.toml: every key unitless, used as written; the split constants."""
    from biofilm_jax.config import config_from_dict, config_to_dict, time_unit

    cfg = load_config("configs/seed_code.toml")
    d = cfg.params.to_dict()
    assert cfg.units == "code" and cfg.mode == "quasi3d"
    assert (d["R"], d["l0"], d["l_div"], d["E0"], d["E_surface"]) == (1.0, 1.5, 5.0, 1.0, 1.0)
    assert (d["E_surface_sph"], d["Sigma0"], d["Sigma0_sph"], d["Sigma0_cc"]) == (100.0, 0.1, 0.1, 0.0)
    assert (d["alpha_mean"], d["alpha_sd"], d["eta1"], d["eta0"]) == (1.0, 0.2, 0.1, 0.001)
    assert d["delta0"] == pytest.approx((0.1 / 4) ** (2 / 3), rel=1e-14)
    assert (cfg.run.t_end, cfg.run.frame_interval, cfg.run.division_angle_sd) == (7.5, 0.1, 0.0)
    assert cfg.run.torque_noise == 5e-9 and (cfg.run.scheme, cfg.run.dt) == ("semi_implicit", 2.5e-4)
    assert cfg.init.founder_length == 2.0
    back = config_from_dict(json.loads(json.dumps(config_to_dict(cfg))))
    assert back.units == "code" and back.params.to_dict() == d and back.init == cfg.init
    assert time_unit("code").time == "t.u." and time_unit("si") == time_unit(None)
    assert time_unit("si").time_scale == 3600.0


def test_si_configs_unchanged_by_the_new_keys():
    """The new options default to today's behaviour and stay out of the stored config."""
    from biofilm_jax.config import config_to_dict

    cfg = load_config("configs/default.toml")
    assert cfg.units == "si" and cfg.run.torque_noise == 0.0 and cfg.init.founder_length is None
    assert cfg.params.E_surface_sph is None and cfg.params.Sigma0_sph is None and cfg.params.Sigma0_cc is None
    assert "units" not in config_to_dict(cfg)
    # in SI, the separate constants and the new options carry units
    c = parse_config({"params": {"E_surface_sph_kPa": 2.0, "Sigma0_sph_pN_per_um": 3.0, "Sigma0_cc_mN_per_m": 1e-3},
                      "run": {"torque_noise_pN_um": 1e-3}, "init": {"founder_length_um": 1.6}})
    assert (c.params.E_surface_sph, c.params.Sigma0_sph, c.params.Sigma0_cc) == (2000.0, 3.0, 1.0)
    assert c.run.torque_noise == 1e-3 and c.init.founder_length == 1.6


_CODE_MIN = {"model": {"units": "code"},
             "params": {"R": 1.0, "l0": 1.5, "E0": 1.0, "Sigma0": 0.1, "alpha_mean": 1.0, "eta1": 0.1,
                        "eta0": 0.001},
             "run": {"t_end": 1.0, "dt": 0.01, "frame_interval": 0.1}}


def _with(section, key, value, drop=None):
    d = {k: dict(v) for k, v in _CODE_MIN.items()}
    d.setdefault(section, {})
    if drop:
        d[section].pop(drop)
    if key is not None:
        d[section][key] = value
    return d


@pytest.mark.parametrize("doc, message", [
    (_with("params", "R_um", 1.0, drop="R"), "params.R_um: code units ([model] units = \"code\") take no unit: write R"),
    (_with("params", None, None, drop="eta1"), "params.eta1 is missing: code units"),
    (_with("params", None, None, drop="Sigma0"), "params.Sigma0 is missing"),
    (_with("run", "t_end_h", 1.0, drop="t_end"), "run.t_end_h = 1.0: code units ([model] units = \"code\") take no unit: write t_end"),
    (_with("run", None, None, drop="dt"), "run.dt is missing: code units"),
    (_with("run", "torque_noise", -1.0), "run.torque_noise = -1.0 is not allowed: must be >= 0"),
    (_with("init", "founder_length_um", 2.0), "init.founder_length_um = 2.0: code units"),
    (_with("params", "E_surface_sph", 0.0), "params.E_surface_sph = 0 is not allowed: must be > 0"),
    (_with("params", "Sigma0_cc", -0.1), "params.Sigma0_cc = -0.1 is not allowed: must be >= 0"),
    (_with("model", "units", "cgs"), "model.units = 'cgs' is not allowed: must be one of si, code"),
    (_with("run", "frame_interval", 0.001), "run.frame_interval = 0.001 is not allowed: must be >= run.dt = 0.01"),
])
def test_code_unit_errors_are_one_line(doc, message):
    with pytest.raises(ConfigError) as e:
        parse_config(doc)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_code_units_take_values_as_written():
    cfg = parse_config(_CODE_MIN)
    p = cfg.params.to_dict()
    assert (p["R"], p["alpha_mean"], p["eta0"], cfg.run.t_end, cfg.run.dt) == (1.0, 1.0, 0.001, 1.0, 0.01)
    assert p["alpha_sd"] == pytest.approx(0.2)  # the seed's relative s.d. unless given
    assert p["E_surface"] == 1.0 and "E_surface_sph" not in p
