"""Batched runs (`sim.batch`, `sim.sweep`, ``biofilm-jax sweep``).

The reference for every batched member is the single run (`run.simulate`) with the same
config: the same equations, so the same cells (ids, parents, divisions) and positions
equal to round-off — the batch only re-prunes its contact lists when any member needs it
and shares one capacity and grid, which changes the order of the pair sums, never the
set of pairs.  The runs are small (a few to ~30 cells, 2 h, float64) so that round-off
has no instability to grow through; capacity 4 forces the shared capacity to grow
mid-chunk (the chunk redone for every member).
"""

import dataclasses
import json
import os
import re
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

from biofilm_jax.cli import main
from biofilm_jax.config import parse_config
from biofilm_jax.errors import ConfigError, NonFiniteStateError
from biofilm_jax.io import RunFile
from biofilm_jax.sim.batch import Batch
from biofilm_jax.sim.run import resume, simulate
from biofilm_jax.sim.sweep import Member, parse_grid, simulate_batch, sweep_members
from conftest import by_id

RUN = {"t_end_h": 2.0, "dt_s": 2.0, "frame_interval_min": 10, "dtype": "float64", "capacity": 4}
MEMBERS = [({}, 0), ({"l0_um": 1.5}, 1), ({"delta0_over_R": 0.06}, 2)]


def cfg_of(params, seed, **run):
    return parse_config({"model": {"mode": "quasi3d"}, "params": params, "run": {**RUN, "seed": seed, **run}})


def members(**run):
    return [Member(f"m{k}", {}, seed, [], cfg_of(p, seed, **run)) for k, (p, seed) in enumerate(MEMBERS)]


@pytest.fixture(scope="module")
def batch_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    res = simulate_batch(members(), out, progress=False, vector_width=3)  # the 3 members vmapped together
    singles = [simulate(m.cfg, progress=False) for m in members()]
    return out, res, singles


def test_member_equals_the_single_run(batch_run):
    """Each member: the same cells (ids, parents, birth times) as its single run, and the
    same positions, orientations and lengths to round-off (float64)."""
    _, res, singles = batch_run
    assert not res.failures
    for got, want in zip(res.results, singles):
        a, b = by_id(got.cells), by_id(want.cells)
        assert np.array_equal(a["id"], b["id"]) and np.array_equal(a["parent"], b["parent"])
        assert len(a["id"]) >= 8  # a few generations, with contacts
        for k in ("r", "n", "l", "t_birth"):
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-9)
        assert got.summary["n_removed"] == want.summary["n_removed"]
    # the members differ from each other (their own parameters and seeds took effect)
    assert len({len(r.cells["id"]) for r in res.results} | {float(r.cells["r"][0, 0]) for r in res.results}) > 1


def test_shared_capacity_grew_and_no_cell_was_lost(batch_run):
    """Started at 4 slots: the shared capacity grew mid-chunk; in every member file, at
    every frame, founders + divisions = alive + removed, and every event is logged."""
    out, res, _ = batch_run
    assert all(r.summary["capacity"] > 4 for r in res.results)
    for path in res.paths:
        rf = RunFile(path)
        assert rf.n_frames == 1 + 12
        assert np.all(rf.counts + rf.n_removed == 1 + rf.n_divisions)
        assert len(rf.events()["divisions"]["t"]) == rf.n_divisions[-1]
    manifest = json.loads((out / "sweep.json").read_text())
    assert [m["state"] for m in manifest["members"]] == ["done"] * 3


def test_member_files_are_normal_run_files(batch_run, tmp_path):
    """A member's file resumes alone with `resume` (here: 10 min further)."""
    _, res, _ = batch_run
    path = tmp_path / "member.h5"
    path.write_bytes(open(res.paths[1], "rb").read())
    more = resume(path, progress=False, t_end=2.0 * 3600 + 600)
    assert RunFile(path).n_frames == 1 + 13 and more.t == pytest.approx(2.0 * 3600 + 600)


def test_interrupted_sweep_resumes_to_the_same_frames(batch_run, tmp_path):
    """Stopped after 5 chunks, then run again on the same directory: the members end with
    the frames of the uninterrupted sweep, bit for bit."""
    out, res, _ = batch_run
    simulate_batch(members(), tmp_path, progress=False, stop_after_frames=5, vector_width=3)
    assert RunFile(tmp_path / "m0.h5").n_frames == 6
    again = simulate_batch(members(), tmp_path, progress=False, vector_width=3)
    for k in range(3):
        a, b = RunFile(again.paths[k]), RunFile(res.paths[k])
        assert a.n_frames == b.n_frames
        for f in (5, 6, a.n_frames - 1):
            fa, fb = a.frame(f), b.frame(f)
            assert all(np.array_equal(fa[key], fb[key]) for key in ("r", "n", "l", "id"))


def test_a_failing_member_is_reported_and_the_others_finish(batch_run):
    """A NaN planted in member 1's founder: member 1 stops with the single run's error
    (naming the quantity, the cell and the time); members 0 and 2 reach the end with the
    cells of their clean runs.  The three are vmapped together (as in `batch_run`, whose
    programs this reuses): the case where members share a program's skip conditions
    (`loops.any_member`) and could feel each other.  One member at a time (the CPU's
    default width, `lax.map`) shares nothing between members; that path runs in the
    four-device test and the sweep command's, without a failure."""
    _, res, _ = batch_run
    b = Batch([m.cfg for m in members()], ["a", "b", "c"], vector_width=3)  # vmapped together, as batch_run
    carries = b.founders()
    c1 = carries[1].cells
    carries[1] = dataclasses.replace(carries[1], cells=c1.replace(r=c1.r.at[0, 0].set(jnp.nan)))
    for _ in range(b.n_frames):
        carries = b.advance(carries, b.steps_left(carries[0]))
        if b.outgrown({k: np.asarray(c.cells.r)[np.asarray(c.cells.alive), :2] for k, c in enumerate(carries)}):
            b.regrid(carries)
    assert list(b.failed) == [1]
    err = b.failed[1].error
    assert isinstance(err, NonFiniteStateError) and "cell id 0" in str(err) and "t = 2 s" in str(err)
    for k in (0, 2):
        got, want = by_id({f: getattr(carries[k].cells, f)[carries[k].cells.alive] for f in ("id", "r")}), \
            by_id({f: res.results[k].cells[f] for f in ("id", "r")})
        assert np.array_equal(got["id"], want["id"])
        np.testing.assert_allclose(got["r"], want["r"], atol=1e-9)


def test_four_host_devices_give_the_one_device_results(batch_run, tmp_path):
    """The same batch on 4 (forced) host CPU devices, in a subprocess: the members sharded
    one per device (3 members + 1 idle), each alone (``lax.map``, not vmapped), give the
    cells of the one-device batch (vmapped)."""
    script = textwrap.dedent(f"""
        import sys, numpy as np, jax
        sys.path[:0] = [{os.path.dirname(__file__)!r}, {os.path.dirname(os.path.dirname(__file__))!r}]  # test_batch, conftest
        assert len(jax.devices()) == 4, jax.devices()
        from test_batch import members
        from biofilm_jax.sim.sweep import simulate_batch
        res = simulate_batch(members(), None, progress=False)
        np.savez({str(tmp_path / 'four.npz')!r}, **{{f"{{k}}_{{f}}": res.results[k].cells[f]
                 for k in range(3) for f in ("id", "r", "n")}})
    """)
    dump = tmp_path / "hlo"
    env = dict(os.environ, JAX_ENABLE_X64="1", XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} "  # (the suite's, conftest)
               f"--xla_force_host_platform_device_count=4 --xla_dump_to={dump} --xla_dump_hlo_as_text "
               "--xla_dump_hlo_pass_re=^$")
    subprocess.run([sys.executable, "-c", script], check=True, env=env, timeout=600)
    # No program of the batch holds a collective: XLA:CPU aborts the process when one device
    # is 40 s late to a rendezvous, and the members' reads after each chunk (`batch.member`)
    # were all-reduces until they were made on the host (this test was killed so, twice, on
    # a loaded host).  The control: the dump holds the chunk's program.
    programs = {f.name: f.read_text() for f in dump.glob("*after_optimizations.txt")}
    assert any("run_chunk_batch" in name for name in programs), sorted(programs)[:5]
    collective = re.compile(r" (all-reduce|all-gather|all-to-all|collective-permute|reduce-scatter)(-start)?\(")
    with_collectives = [name for name, text in programs.items() if collective.search(text)]
    assert not with_collectives, with_collectives
    four = np.load(tmp_path / "four.npz")
    _, res, _ = batch_run
    for k in range(3):
        a = by_id({f: four[f"{k}_{f}"] for f in ("id", "r", "n")})
        b = by_id({f: res.results[k].cells[f] for f in ("id", "r", "n")})
        assert np.array_equal(a["id"], b["id"])
        np.testing.assert_allclose(a["r"], b["r"], atol=1e-9)
        np.testing.assert_allclose(a["n"], b["n"], atol=1e-9)


@pytest.mark.slow  # two more compilations in subprocesses (~1.5 min); the 4-device test covers the sharding
def test_two_processes_give_the_one_device_results(batch_run, tmp_path):
    """The same batch over two processes (``jax.distributed`` on this host, 2 CPU devices
    each, gloo collectives): every process runs the host side of the whole batch, the
    four devices share the members; the cells equal the one-device batch's."""
    script = textwrap.dedent(f"""
        import sys, numpy as np, jax
        pid, port = int(sys.argv[1]), sys.argv[2]
        jax.distributed.initialize(coordinator_address=f"localhost:{{port}}", num_processes=2, process_id=pid)
        assert len(jax.devices()) == 4 and len(jax.local_devices()) == 2
        sys.path[:0] = [{os.path.dirname(__file__)!r}, {os.path.dirname(os.path.dirname(__file__))!r}]  # test_batch, conftest
        from test_batch import members
        from biofilm_jax.sim.sweep import simulate_batch
        res = simulate_batch(members(), None, progress=False)
        np.savez({str(tmp_path)!r} + f"/p{{pid}}.npz", **{{f"{{k}}_{{f}}": res.results[k].cells[f]
                 for k in range(3) for f in ("id", "r")}})
    """)
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, XLA_FLAGS=f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2",
               JAX_ENABLE_X64="1")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(i), str(port)], env=env) for i in (0, 1)]
    assert [p.wait(timeout=900) for p in procs] == [0, 0]
    _, res, _ = batch_run
    for pid in (0, 1):
        got = np.load(tmp_path / f"p{pid}.npz")
        for k in range(3):
            a = by_id({f: got[f"{k}_{f}"] for f in ("id", "r")})
            b = by_id({f: res.results[k].cells[f] for f in ("id", "r")})
            assert np.array_equal(a["id"], b["id"])
            np.testing.assert_allclose(a["r"], b["r"], atol=1e-9)


def test_sweep_command_writes_the_table_and_member_files(tmp_path, capsys):
    """``biofilm-jax sweep`` over two ℓ0 × one seed: the JSON rows name each member's
    values, and its file holds the run (alive count = the file's last frame)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[run]\nt_end_h = 0.5\ndt_s = 2.0\nframe_interval_min = 10\ndtype = "float64"\ncapacity = 4\n')
    rc = main(["sweep", str(cfg), "--grid", "params.l0_um=1,1.5", "--seeds", "1", "--out", str(tmp_path / "o"),
               "--json", "--quiet", "--plots", str(tmp_path / "plots")])
    assert rc == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert [(r["l0_um"], r["seed"]) for r in rows] == [(1.0, 0), (1.5, 0)]
    for r in rows:
        assert r["n_alive"] == RunFile(r["file"]).counts[-1] and r["state"] == "done"
    assert (tmp_path / "o" / "sweep.csv").exists() and (tmp_path / "plots" / "sweep_l0_um.png").exists()


@pytest.mark.parametrize("item, words", [
    ("params.nope_um=1,2", "nope_um"),
    ("run.dt_s=1,2", "run.dt_s"),
    ("params.l0_um=1,x", "params.l0_um"),
    ("params.l0_um", "params.l0_um"),
    ("params.l0_um=-1", "l0_um"),
])
def test_bad_grid_is_one_line_naming_the_key(item, words, capsys):
    assert main(["sweep", "--grid", item, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and err.startswith("biofilm-jax sweep: error:")


def test_grid_expansion():
    assert parse_grid(["params.l0_um=0.5,1", "params.eta1_Pa_s=1e5"]) == {"params.l0_um": [0.5, 1.0],
                                                                          "params.eta1_Pa_s": [1e5]}
    ms = sweep_members(None, {"params.l0_um": [0.5, 1.0]}, 2)
    assert [(m.values["params.l0_um"], m.seed) for m in ms] == [(0.5, 0), (0.5, 1), (1.0, 0), (1.0, 1)]
    assert [float(m.cfg.params.l0) for m in ms] == [0.5, 0.5, 1.0, 1.0]
    with pytest.raises(ConfigError, match="--seeds"):
        sweep_members(None, {}, 0)


def test_an_optional_parameter_given_for_some_members_only_is_one_line():
    """Members stack into one parameter pytree: an optional constant (params.OPTIONAL)
    given for one member and not another is refused with one line naming it."""
    import dataclasses

    from biofilm_jax.config import load_config
    from biofilm_jax.sim.batch import check_compatible

    cfg = load_config("configs/small.toml")
    other = dataclasses.replace(cfg, params=cfg.params.replace(Sigma0_sph=0.5 * cfg.params.Sigma0))
    with pytest.raises(ConfigError, match=r"params\.Sigma0_sph is given for member 1 only"):
        check_compatible([cfg, other])
    check_compatible([other, dataclasses.replace(other)])  # given for both: fine
