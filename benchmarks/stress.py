"""The stress suite (issue 16): random configs, damaged files, kills, a full disk.

    .venv/bin/python benchmarks/stress.py                      # the long version (< 30 min)
    .venv/bin/python benchmarks/stress.py --configs 60 --kills 4   # a small one

Prints its tallies:

* configs tried / ran / clean errors / tracebacks (must be 0) / hangs (must be 0):
  random TOML configs (`random_toml`) through ``biofilm-jax params`` (every one, in
  process), ``run`` (the ones that load, shortened to two frames, in a worker process),
  the continuum config loader and ``stability`` (a share of them).  "ran": exit 0 and
  every number written finite; "clean error": exit 1 or 2 with one line
  ``biofilm-jax: error: …`` that names a key of the config (or the file);
  "traceback": anything else.
* kills / files readable / resumes identical: a run killed (SIGKILL or SIGINT) at a
  random moment — half of them with a frame and a checkpoint every step, so that the
  kill often lands in a write — then opened (every frame up to the last complete one
  must equal the uninterrupted run's) and resumed (every frame and event must equal
  the uninterrupted run's, bit for bit).
* cells lost: in every frame of every file, alive + removed = founders + divisions.
* disk full: a run into a tiny tmpfs (or, without mount rights, under RLIMIT_FSIZE):
  one clear line and a file intact up to its last frame.

The tests in tests/stress use the same functions on a few cases.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PYTHON = sys.executable
BIOFILM_JAX = [os.path.join(os.path.dirname(PYTHON), "biofilm-jax")]
SMALL = os.path.join(ROOT, "configs", "small.toml")
ERROR_LINE = re.compile(r"^biofilm-jax( [a-z-]+)?: error: .+$")

# ----------------------------------------------------------------------------- random configs

#: The keys of each section a random config draws from (right, wrongly spelt, unitless).
KEYS = {
    "model": ["mode", "units", "color"],
    "params": ["R_um", "R_nm", "R", "R_furlong", "l0_um", "l0_mm", "E0_Pa", "E0_kPa", "Y_Pa", "nu",
               "E_surface_Pa", "Sigma0_pN_per_um", "delta0_over_R", "delta0_um", "t_double_min",
               "t_double_h", "alpha_mean_per_h", "alpha_sd_rel", "alpha_sd_per_h", "eta0_Pa_s",
               "eta1_Pa_s", "eta1_mPa_s", "eta0_over_eta1", "E_surface_sph_Pa", "Sigma0_sph_pN_per_um",
               "Sigma0_cc_pN_per_um", "eta2_Pa_s", "t_double"],
    "run": ["t_end_h", "t_end_min", "t_end_s", "t_end", "dt_s", "dt_min", "dt", "frame_interval_min",
            "frame_interval_s", "checkpoint_every", "seed", "dtype", "capacity", "skin_um", "scheme",
            "tol_R", "max_substeps", "division_angle_sd_rad", "torque_noise_pN_um", "speed", "max_step_R"],
    "init": ["n_cells", "spacing_um", "founder_length_um", "founder_length", "shape"],
}
#: Plausible values per key (the random draw mixes these with hostile ones).
GOOD = {"mode": ["quasi3d", "full3d"], "units": ["si"], "scheme": ["semi_implicit", "euler", "adaptive"],
        "dtype": ["float32", "float64"], "R_um": [0.5, 0.8, 1.2], "l0_um": [0.5, 1.0, 2.0],
        "E0_Pa": [30.0, 300.0, 3e4], "nu": [0.3, 0.49], "delta0_over_R": [0.01, 0.04, 0.3],
        "t_double_min": [20.0, 35.0, 90.0], "eta1_Pa_s": [2e3, 2e5], "eta0_over_eta1": [1e-4, 1e-2, 1.0],
        "dt_s": [0.5, 1.0, 2.0], "t_end_h": [0.02, 0.05], "frame_interval_min": [0.5, 1.0],
        "n_cells": [1, 2, 4], "seed": [0, 1, 7], "capacity": [0, 64, 128], "checkpoint_every": [1, 2],
        "alpha_sd_rel": [0.0, 0.2], "skin_um": [0.5, 1.0], "tol_R": [1e-3], "max_substeps": [100, 1000],
        "spacing_um": [3.0, 4.0], "max_step_R": [0.0, 0.5, 1.0]}
HOSTILE = [float("nan"), float("inf"), -float("inf"), 0, 0.0, -1, -1e-9, 1e308, 1e300, 1e30, 1e-300, 1e-30,
           2**63, 2**64 + 1, -2**63, True, "", "abc", "1.0", [1, 2], {"a": 1}, 3, 0.5, 1e6, 1e-6]


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"


def random_toml(rng: random.Random) -> str:
    """A random config's TOML text: mostly plausible keys and values, each section and key
    sometimes unknown, unitless, hostile (NaN, inf, 0, negative, huge, tiny, wrong type),
    duplicated or in conflict with another (E0 and Y; δ0 and Σ0)."""
    lines = []
    sections = [s for s in KEYS if rng.random() < 0.7]
    if rng.random() < 0.08:
        sections.append(rng.choice(["param", "continuum", "Run", "extra"]))
    for sec in sections:
        lines.append(f"[{sec}]")
        pool = KEYS.get(sec, ["x", "R_um"])
        good = [k for k in pool if k in GOOD]
        keys = {rng.choice(good if good and rng.random() < 0.85 else pool) for _ in range(rng.randint(0, 4))}
        for key in sorted(keys):
            u = rng.random()
            if u < 0.8 and key in GOOD:
                v = rng.choice(GOOD[key])
            elif u < 0.9 and key in GOOD and isinstance(GOOD[key][0], float):
                v = rng.choice(GOOD[key]) * 10 ** rng.uniform(-3, 3)
            else:
                v = rng.choice(HOSTILE)
            lines.append(f"{key} = {_toml_value(v)}")
            if rng.random() < 0.01:
                lines.append(f"{key} = {_toml_value(v)}")  # duplicate key: TOML error
    if rng.random() < 0.03:
        lines.append(rng.choice(["run = 3", "params = \"x\"", "= 1", "[run", "x = "]))
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- outcomes


def names_a_key(msg: str, names) -> bool:
    """Whether an error line names what is wrong: one of ``names`` (keys, sections, the
    file), or a ``section.key`` / ``[section]`` / ``--option`` of its own (a missing key)."""
    return any(n in msg for n in names) or bool(re.search(r"\b[a-z]+(\.[a-z]+)?\.[A-Za-z0-9_]+\b|\[[a-z.]+\]|--[a-z]", msg))


def classify(rc, out: str, err: str, names=()) -> str:
    """'ran', 'clean' (exit 1/2 and one error line naming one of ``names``) or 'traceback'
    (anything else: a traceback, several lines, an error naming nothing, NaN printed)."""
    if rc == 0:
        return "traceback" if re.search(r"\bnan\b|\binf\b", out, re.I) else "ran"
    lines = [ln for ln in err.strip().splitlines() if ln.strip() and "Warning" not in ln and "warn(" not in ln]
    if rc in (1, 2) and len(lines) == 1 and ERROR_LINE.match(lines[0]):
        return "clean" if not names or names_a_key(lines[0], names) else "unnamed"
    return "traceback"


def config_names(text: str, path: str) -> list:
    """What a clean error may name: a key or section of the text, or the file."""
    names = re.findall(r"^\s*([A-Za-z0-9_]+)\s*=", text, re.M) + re.findall(r"^\[([^\]]*)\]", text, re.M)
    return names + [path, "TOML", "run.dt", "params"]


def cli(argv) -> tuple:
    """(exit code, stdout, stderr) of ``biofilm-jax ARGV`` in this process; an exception
    escaping ``main`` is returned as exit code None with its traceback as stderr."""
    from biofilm_jax.cli import main

    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(list(argv))
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else 2
    except BaseException:  # noqa: BLE001 - the point is to see every escape
        import traceback

        return None, out.getvalue(), err.getvalue() + traceback.format_exc()
    return rc, out.getvalue(), err.getvalue()


def params_outcome(text: str, workdir: str) -> str:
    """``biofilm-jax params`` on the text (in process)."""
    path = os.path.join(workdir, "cfg.toml")
    with open(path, "w") as f:
        f.write(text)
    return classify(*cli(["params", path]), names=config_names(text, path))


def short_run(cfg, k: int):
    """The config cut to two frames of k steps (a few seconds of CPU; k in {1, 10, 40})."""
    fi = cfg.run.dt * k
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, frame_interval=fi, t_end=2 * fi,
                                                            capacity=min(cfg.run.capacity, 4096)))


def file_problems(path: str, founders: int) -> list:
    """What is wrong with a run file's numbers: a non-finite value written, or cells lost
    (alive + removed != founders + divisions in a frame)."""
    from biofilm_jax.io import RunFile

    rf = RunFile(path)
    bad = []
    for k in range(rf.n_frames):
        fr = rf.frame(k)
        for name in ("r", "n", "l", "alpha", "t_birth"):
            if not np.all(np.isfinite(fr[name])):
                bad.append(f"frame {k}: non-finite {name}")
        if len(fr["l"]) + fr["n_removed"] != founders + fr["n_divisions"]:
            bad.append(f"frame {k}: cells lost ({len(fr['l'])} + {fr['n_removed']} != "
                       f"{founders} + {fr['n_divisions']})")
    return bad


def run_outcome(text: str, workdir: str, k: int) -> dict:
    """The short run of a config that loads (in this process, i.e. the worker)."""
    from biofilm_jax.config import load_config
    from biofilm_jax.errors import BiofilmError
    from biofilm_jax.sim.run import simulate

    path, out = os.path.join(workdir, "run.toml"), os.path.join(workdir, "run.h5")
    with open(path, "w") as f:
        f.write(text)
    try:
        cfg = short_run(load_config(path), k)
        simulate(cfg, out, progress=False)
    except BiofilmError as e:
        msg = str(e)
        return {"outcome": "clean" if "\n" not in msg else "traceback", "msg": msg[:300]}
    except Exception as e:  # noqa: BLE001
        import traceback

        return {"outcome": "traceback", "msg": f"{type(e).__name__}: {e}"[:300], "tb": traceback.format_exc()[-2000:]}
    bad = file_problems(out, cfg.init.n_cells)
    lost = sum("lost" in b for b in bad)
    return {"outcome": "traceback" if bad else "ran", "msg": "; ".join(bad[:3]), "lost": lost}


def worker() -> None:
    """Read JSON requests from stdin, answer one JSON line each (the `run` stage)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    workdir = tempfile.mkdtemp(prefix="stress_worker_")
    for line in sys.stdin:
        req = json.loads(line)
        if req["what"] == "run":
            res = run_outcome(req["text"], workdir, req["k"])
        else:  # stability
            path = os.path.join(workdir, "st.toml")
            with open(path, "w") as f:
                f.write(req["text"])
            rc, out, err = cli(["stability", path, f"--lengths={req['lengths']}", "--json", "--no-plot"])
            res = {"outcome": classify(rc, out, err, names=config_names(req["text"], path) + ["--lengths"]),
                   "msg": (err or out)[-300:]}
        print(json.dumps(res), flush=True)


class Worker:
    """The worker process (compiled programs kept between configs); one that stalls past
    ``limit`` seconds on a config is killed (a hang) and restarted."""

    def __init__(self, limit: float = 240.0):
        self.limit, self.p = limit, None

    def ask(self, req: dict) -> dict:
        if self.p is None or self.p.poll() is not None:
            env = dict(os.environ, BIOFILM_JAX_CACHE=os.environ.get("BIOFILM_JAX_CACHE", ""), TMPDIR=tempfile.gettempdir())
            self.p = subprocess.Popen([PYTHON, __file__, "--worker"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.DEVNULL, text=True, env=env, cwd=ROOT)
        self.p.stdin.write(json.dumps(req) + "\n")
        self.p.stdin.flush()
        import select

        ready, _, _ = select.select([self.p.stdout], [], [], self.limit)
        line = self.p.stdout.readline() if ready else ""
        if not line:
            self.close()
            return {"outcome": "hang", "msg": "no answer within the limit (or the worker died)"}
        return json.loads(line)

    def close(self):
        if self.p is not None:
            if self.p.poll() is None:
                self.p.kill()
            self.p.wait()
            self.p = None


# ----------------------------------------------------------------------------- damaged files


def damaged_files(workdir: str, good: str) -> dict:
    """name → path of every kind of bad run file: missing, empty, truncated (of a real run
    file), not HDF5, HDF5 of another program, a directory, a run file with a dataset gone."""
    import h5py

    out = {"missing": os.path.join(workdir, "missing.h5")}
    open(out.setdefault("empty", os.path.join(workdir, "empty.h5")), "w").close()
    with open(good, "rb") as f:
        data = f.read()
    for frac in (0.1, 0.5, 0.9):
        with open(out.setdefault(f"truncated{frac}", os.path.join(workdir, f"trunc{frac}.h5")), "wb") as f:
            f.write(data[: int(len(data) * frac)])
    with open(out.setdefault("text", os.path.join(workdir, "text.h5")), "w") as f:
        f.write("not a run\n")
    with h5py.File(out.setdefault("other_hdf5", os.path.join(workdir, "other.h5")), "w") as f:
        f["x"] = np.arange(3)
    os.makedirs(out.setdefault("directory", os.path.join(workdir, "dir.h5")), exist_ok=True)
    gone = out.setdefault("dataset_gone", os.path.join(workdir, "gone.h5"))
    shutil.copyfile(good, gone)
    with h5py.File(gone, "a") as f:
        del f["cells/l"]
    flipped = out.setdefault("bytes_flipped", os.path.join(workdir, "flipped.h5"))
    raw = bytearray(data)
    for i in range(2048, len(raw), 997):
        raw[i] ^= 0xFF
    with open(flipped, "wb") as f:
        f.write(bytes(raw))
    return out


#: Every command that reads a run file, with the extra arguments it needs.
FILE_COMMANDS = {"resume": [], "render": ["--out", "{tmp}/x.png"], "analyze": ["--no-forces"],
                 "view": ["--out", "{tmp}/x.html", "--no-pressure"], "export": ["--vtk", "{tmp}/vtk", "--no-pressure"]}


# ----------------------------------------------------------------------------- kills


def run_command(config: str, out: str, sets=()) -> list:
    return BIOFILM_JAX + ["run", config, "--out", out, "--quiet"] + sum(
        (["--set", s] for s in sets), [])


def frames_equal(a: str, b: str, n: int | None = None) -> bool:
    """Frames (all, or the first n) and — for whole files — events of two run files equal bit for bit."""
    from biofilm_jax.io import RunFile

    ra, rb = RunFile(a), RunFile(b)
    m = ra.n_frames if n is None else n
    if n is None and ra.n_frames != rb.n_frames or m > min(ra.n_frames, rb.n_frames):
        return False
    for k in range(m):
        fa, fb = ra.frame(k), rb.frame(k)
        if any(not np.array_equal(fa[f], fb[f]) for f in ("r", "n", "l", "alpha", "id", "parent", "t_birth", "t")):
            return False
    if n is None:
        ea, eb = ra.events(), rb.events()
        return all(np.array_equal(ea[g][f], eb[g][f]) for g in ea for f in ea[g])
    return True


def frames_written(out: str) -> int:
    """Frames a run being written has flushed so far (0 if it cannot be read just now)."""
    import h5py

    try:
        with h5py.File(out, "r", locking=False) as f:
            return int(f["frames/t"].shape[0])
    except (OSError, KeyError, RuntimeError):
        return 0


def wait_for_chunks(p, out: str, timeout: float = 900.0, frames: int = 2) -> float:
    """Wait until the run ``p`` writing ``out`` has written ``frames`` frames (2: a frame
    after frame 0, start-up and compile done); the time that took (s), or -1 if the
    process ended first."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout and p.poll() is None:
        if os.path.exists(out) and frames_written(out) >= frames:
            return time.perf_counter() - t0
        time.sleep(0.05)
    return -1.0


def timed_reference(config: str, sets: list, ref: str) -> float:
    """Run the uninterrupted reference; the seconds it spends writing chunks (after start-up)."""
    p = subprocess.Popen(run_command(config, ref, sets), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    wait_for_chunks(p, ref)
    t0 = time.perf_counter()
    assert p.wait() == 0
    return time.perf_counter() - t0


def kill_trial(config: str, sets: list, ref: str, workdir: str, rng: random.Random, sig: int,
               start_delay: float, span: float) -> dict:
    """One run killed by ``sig`` at a random moment of its chunks, then read and resumed:
    after a frame drawn uniformly from the reference's 2 … n − 1 (``span``: the reference's
    writing time, s, so span/n ≈ one chunk and its write), plus a random part of one
    chunk's time — a moment counted in frames, not in seconds, so that it lands inside the
    run however loaded the machine (drawn over ``span`` s, 27 of the 50 files killed in the
    long run already held every frame); start_delay < 0: at a random moment up to
    |start_delay| s after the start (start-up, compile, frame 0)."""
    from biofilm_jax.errors import RunFileError
    from biofilm_jax.io import RunFile

    out = os.path.join(workdir, "killed.h5")
    with contextlib.suppress(FileNotFoundError):
        os.remove(out)
    # SIGINT as at a terminal: a background job of a non-interactive shell (nohup, `&`)
    # inherits SIGINT ignored, and the SIGINT trials of the 22 Dec long run then tested
    # nothing (every one of 14 ran to its end)
    p = subprocess.Popen(run_command(config, out, sets), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         env=dict(os.environ), cwd=ROOT,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    if start_delay < 0:
        time.sleep(rng.uniform(0, -start_delay))
    else:
        n_ref = RunFile(ref).n_frames
        wait_for_chunks(p, out, frames=rng.randint(2, max(2, n_ref - 1)))
        time.sleep(rng.uniform(0, span / max(1, n_ref - 1)))
    finished = p.poll() is not None
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    res = {"signal": signal.Signals(sig).name, "finished_first": finished, "readable": False,
           "prefix_identical": False, "resumed_identical": False, "lost": 0, "rc": p.returncode,
           # the signal stopped the run: SIGKILL → −9, Ctrl-C → the CLI's 130 (or −2 before
           # Python's handler exists); a run that had already ended does not count
           "took_effect": finished or p.returncode in ((-9,) if sig == signal.SIGKILL else (130, -2))}
    if not os.path.exists(out):
        res.update(readable=True, prefix_identical=True, resumed_identical=True, note="killed before the file existed")
        return res
    try:
        rf = RunFile(out)
        res["frames"] = rf.n_frames
        res["readable"] = True
        res["prefix_identical"] = frames_equal(out, ref, rf.n_frames)
        res["lost"] = len([b for b in file_problems(out, 1) if "lost" in b])
    except RunFileError as e:
        res["error"] = str(e)
        return res
    r = subprocess.run(BIOFILM_JAX + ["resume", out, "--quiet"], capture_output=True,
                       text=True, cwd=ROOT, timeout=600)
    res["resume_rc"] = r.returncode
    res["resumed_identical"] = r.returncode == 0 and frames_equal(out, ref)
    if r.returncode:
        res["resume_err"] = r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else []
    return res


KILL_SETUPS = {  # name → --set overrides of configs/small.toml
    "frames": ["run.t_end_h=0.5", "run.frame_interval_min=1"],                               # 30 frames
    "writes": ["run.t_end_h=0.1", "run.frame_interval_min=0.05", "run.checkpoint_every=1"],  # a frame + checkpoint / 4 s
}


# ----------------------------------------------------------------------------- disk full


_FSIZE_CHILD = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)       # a write past the limit: EFBIG, not death
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from biofilm_jax.cli import main
sys.exit(main({argv!r}))
"""


@contextlib.contextmanager
def small_disk(workdir: str, size_kb: int):
    """(folder, how) of a tiny file system: a tmpfs of size_kb if this process may mount
    one, else None (then `disk_full_trial` limits the file size instead)."""
    mnt = os.path.join(workdir, "tmpfs")
    os.makedirs(mnt, exist_ok=True)
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", mnt],
                        capture_output=True).returncode == 0 if shutil.which("mount") else False
    try:
        yield (mnt, "tmpfs") if ok else (None, "RLIMIT_FSIZE")
    finally:
        if ok:
            subprocess.run(["umount", mnt], capture_output=True)


def disk_full_trial(workdir: str, size_kb: int = 500) -> dict:
    """A run into a tiny disk: one clear line, and the file intact up to its last frame."""
    from biofilm_jax.errors import RunFileError
    from biofilm_jax.io import RunFile

    sets = ["run.t_end_h=4", "run.frame_interval_min=0.333"]
    with small_disk(workdir, size_kb) as (mnt, how):
        out = os.path.join(mnt or workdir, "full.h5")
        argv = ["run", SMALL, "--out", out, "--quiet"] + sum((["--set", s] for s in sets), [])
        if mnt:
            r = subprocess.run(BIOFILM_JAX + argv, capture_output=True, text=True, cwd=ROOT)
        else:
            r = subprocess.run([PYTHON, "-c", _FSIZE_CHILD.format(limit=size_kb * 1024, argv=argv)],
                               capture_output=True, text=True, cwd=ROOT)
        res = {"how": how, "rc": r.returncode, "stderr": r.stderr.strip()[-400:],
               "outcome": classify(r.returncode, r.stdout, r.stderr, names=[out])}
        try:
            rf = RunFile(out)
            res["frames"] = rf.n_frames
            res["intact"] = rf.n_frames > 0 and not file_problems(out, 1)
        except RunFileError as e:
            res["intact"], res["error"] = False, str(e)
    return res


# ----------------------------------------------------------------------------- extreme physics

#: The cases of the extreme-physics table: name → [params] overrides (on configs/default.toml).
PHYSICS_CASES = {
    "default": [],
    "eta0/eta1 = 1e-7": ["params.eta0_over_eta1=1e-7"], "eta0/eta1 = 1e2": ["params.eta0_over_eta1=1e2"],
    "E0 x 0.01": ["params.Y_Pa=4.5"], "E0 x 100": ["params.Y_Pa=45000.0"],
    "delta0/R = 0.001": ["params.delta0_over_R=0.001"], "delta0/R = 0.5": ["params.delta0_over_R=0.5"],
    "l0 = 0.2 um": ["params.l0_um=0.2"], "l0 = 5 um": ["params.l0_um=5.0"],
    "R = 0.3 um": ["params.R_um=0.3"], "R = 2 um": ["params.R_um=2.0"],
}
LADDER = (4.0, 2.0, 1.0, 0.5, 0.25, 0.125)  # × the mode's config dt
BASES = {"quasi3d": os.path.join(ROOT, "configs", "default.toml"), "full3d": os.path.join(ROOT, "configs", "full3d.toml")}


def physics_config(sets: list, mode: str, scheme: str, dt_factor: float, t_end_h: float, steps: int = 100):
    """The mode's config (default.toml, full3d.toml) with ``sets``, the scheme, dt × dt_factor
    and ``steps`` steps a frame (one compiled program for every dt)."""
    from biofilm_jax.config import apply_overrides, parse_config, read_toml

    data = read_toml(BASES[mode])
    if any("eta0" in s for s in sets):
        data["params"] = {k: v for k, v in data["params"].items() if not k.startswith("eta0")}
    data["run"] = {k: v for k, v in data["run"].items() if not k.startswith(("t_end", "frame_interval"))}
    cfg = parse_config(apply_overrides(data, sets + [f"run.scheme='{scheme}'", f"run.t_end_h={t_end_h}"]))
    dt = cfg.run.dt * dt_factor
    frames = max(1, round(cfg.run.t_end / (steps * dt)))  # whole chunks: no chunk of another length to compile
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, dt=dt, frame_interval=steps * dt,
                                                            t_end=frames * steps * dt))


def physics_run(sets: list, mode: str, scheme: str, dt_factor: float, t_end_h: float, steps: int = 100) -> dict:
    """One run: 'ok', or the error it stopped with, or 'SILENT' (non-finite, runaway or lost
    cells that no error reported)."""
    from biofilm_jax.errors import BiofilmError
    from biofilm_jax.sim.run import simulate

    cfg = physics_config(sets, mode, scheme, dt_factor, t_end_h, steps)
    t0 = time.perf_counter()
    try:
        res = simulate(cfg, None, progress=False)
    except BiofilmError as e:
        return {"ok": False, "dt": cfg.run.dt, "error": f"{type(e).__name__}: {e}", "wall": time.perf_counter() - t0}
    c = res.cells
    finite = all(np.all(np.isfinite(c[k])) for k in ("r", "n", "l"))
    runaway = finite and (np.max(np.abs(c["r"][:, 2]), initial=0) > 50 * float(cfg.params.R) + 50
                          or np.max(np.abs(c["r"]), initial=0) > 1e4)
    n, removed = len(c["l"]), res.summary["n_removed"]
    lost = n + removed != cfg.init.n_cells + res.summary["n_divisions"]
    ejected = removed > n  # most cells thrown off the surface: a blow-up no check caught
    ok = finite and not runaway and not lost and not ejected
    error = None if ok else (f"SILENT: {removed} of {n + removed} cells thrown off the surface by t = {res.t:g} s"
                             if ejected else f"SILENT: finite={finite} runaway={runaway} lost={lost}")
    return {"ok": ok, "dt": cfg.run.dt, "error": error, "n": n, "removed": removed,
            "vertical": res.summary["vertical_fraction"], "wall": time.perf_counter() - t0}


def physics_case(sets, mode, scheme, t_end_h, log) -> dict:
    """The largest stable dt of the ladder (from the config's dt: up while stable, down
    while not) and what happens one rung above it."""
    results = {}

    def at(f):
        if f not in results:
            results[f] = physics_run(sets, mode, scheme, f, t_end_h)
            log(f"  {mode} {scheme} {sets} dt x {f}: {results[f]}")
        return results[f]

    i = LADDER.index(1.0)
    if at(1.0)["ok"]:
        while i > 0 and at(LADDER[i - 1])["ok"]:
            i -= 1
    else:
        while i < len(LADDER) - 1 and not at(LADDER[i + 1])["ok"]:
            i += 1
        i += 1
    best = results[LADDER[i]] if i < len(LADDER) else None
    above = results.get(LADDER[i - 1]) if i > 0 else None
    return {"best": best, "above": above, "smallest": results[min(results)]}


def physics_at_dts(t_end_h: float, modes, schemes, cases, dts, steps: int, log) -> str:
    """Each case, mode and scheme at each dt of ``dts`` (s; no ladder), ``steps`` steps a frame:
    one row per run with what it gave (for dt far from the config's, e.g. 1e-3 s)."""
    rows = ["| case | mode | scheme | dt (s) | horizon (h) | outcome | cells (+removed), vertical | wall (s) |",
            "|---|---|---|---|---|---|---|---|"]
    for name in cases:
        for mode in modes:
            for scheme in schemes:
                for dt in dts:
                    base = physics_config(PHYSICS_CASES[name], mode, scheme, 1.0, t_end_h).run.dt
                    r = physics_run(PHYSICS_CASES[name], mode, scheme, dt / base, t_end_h, steps)
                    log(f"  {mode} {scheme} {name} dt {dt:g}: {r}")
                    out = "stable" if r["ok"] else re.sub(r"\s+", " ", r["error"].replace("|", "/"))[:260]
                    cells = f"{r['n']} (+{r['removed']}), {100 * r['vertical']:.0f} %" if "n" in r else "-"
                    rows.append(f"| {name} | {mode} | {scheme} | {dt:g} | {t_end_h:g} | {out} | {cells} | {r['wall']:.0f} |")
                    print(rows[-1], flush=True)
    return "\n".join(rows)


def physics_table(t_end_h: float, modes, schemes, log, cases=None) -> str:
    rows = ["| case | mode | scheme | largest stable dt (s) | cells at t_end, vertical | one rung above it |",
            "|---|---|---|---|---|---|"]
    for name, sets in PHYSICS_CASES.items():
        if cases is not None and name not in cases:
            continue
        for mode in modes:
            for scheme in schemes:
                r = physics_case(sets, mode, scheme, t_end_h, log)
                b = r["best"] or {}
                best = f"{b['dt']:g}" if b else f"< {r['smallest']['dt']:g}"
                beyond = r["above"]["error"] if r["above"] else "(top of the ladder: stable)"
                if not b:
                    beyond = r["smallest"]["error"]
                beyond = re.sub(r"\s+", " ", beyond.replace("|", "/"))[:260]
                rows.append(f"| {name} | {mode} | {scheme} | {best} | {b.get('n', '-')} (+{b.get('removed', '-')} "
                            f"removed), {100 * b.get('vertical', 0):.0f} % | {beyond} |")
                print(rows[-1], flush=True)
    return "\n".join(rows)


# ----------------------------------------------------------------------------- the driver


def config_stage(n: int, seed: int, worker_: Worker, run_share: float, tallies: dict, log) -> None:
    rng = random.Random(seed)
    workdir = tempfile.mkdtemp(prefix="stress_cfg_")
    from biofilm_jax.config import load_config
    from biofilm_jax.errors import BiofilmError

    for i in range(n):
        if i % 50 == 0:
            print(f"  configs {i}/{n}: params {tallies['params']} run {tallies['run']} stability "
                  f"{tallies['stability']}", file=sys.stderr, flush=True)
        text = random_toml(rng)
        o = params_outcome(text, workdir)
        tallies["params"][o] = tallies["params"].get(o, 0) + 1
        if o not in ("ran", "clean"):
            log(f"params #{i}: {o}\n{text}")
        if o == "ran" and rng.random() < run_share:
            path = os.path.join(workdir, "probe.toml")
            with open(path, "w") as f:
                f.write(text)
            try:
                load_config(path)
            except BiofilmError:
                continue
            res = worker_.ask({"what": "run", "text": text, "k": rng.choice([1, 10, 40])})
            tallies["run"][res["outcome"]] = tallies["run"].get(res["outcome"], 0) + 1
            tallies["cells_lost"] += res.get("lost", 0)
            if res["outcome"] not in ("ran", "clean"):
                log(f"run #{i}: {res}\n{text}")
        if rng.random() < 0.02:
            lengths = rng.choice(["0.5,1", "1", "-1,2", "nan", "0", "a,b", "", "1e300", "1e-300,1", "2,,3"])
            res = worker_.ask({"what": "stability", "text": text, "lengths": lengths})
            tallies["stability"][res["outcome"]] = tallies["stability"].get(res["outcome"], 0) + 1
            if res["outcome"] not in ("ran", "clean"):
                log(f"stability #{i} --lengths {lengths!r}: {res}\n{text}")


def file_stage(tallies: dict, log) -> None:
    workdir = tempfile.mkdtemp(prefix="stress_files_")
    good = os.path.join(workdir, "good.h5")
    rc, _, err = cli(["run", SMALL, "--out", good, "--quiet", "--set", "run.t_end_h=0.1",
                      "--set", "run.frame_interval_min=2"])
    assert rc == 0, err
    for name, path in damaged_files(workdir, good).items():
        for cmd, extra in FILE_COMMANDS.items():
            rc, out, err = cli([cmd, path] + [a.format(tmp=workdir) for a in extra])
            o = classify(rc, out, err, names=[path])
            if name == "bytes_flipped" and o == "ran":
                o = "ran"  # damage HDF5 did not notice (raw data): allowed if the numbers are finite
            tallies["files"][o] = tallies["files"].get(o, 0) + 1
            if o not in ("clean", "ran") or (o == "ran" and name not in ("bytes_flipped",)):
                log(f"file {name} / {cmd}: {o}: {err.strip()[-400:]}")


def kill_stage(n: int, seed: int, tallies: dict, log) -> None:
    rng = random.Random(seed)
    workdir = tempfile.mkdtemp(prefix="stress_kill_")
    refs, spans = {}, {}
    for name, sets in KILL_SETUPS.items():
        refs[name] = os.path.join(workdir, f"ref_{name}.h5")
        spans[name] = timed_reference(SMALL, sets, refs[name])
    for i in range(n):
        name = "writes" if i % 2 else "frames"
        sets = KILL_SETUPS[name]
        sig = signal.SIGKILL if rng.random() < 0.7 else signal.SIGINT
        early = i % 10 == 9  # one in ten during start-up, compile or frame 0
        res = kill_trial(SMALL, sets, refs[name], workdir, rng, sig, -20.0 if early else 0.0, 0.95 * spans[name])
        t = tallies["kills"]
        t["kills"] += 1
        t["readable"] += res["readable"]
        t["prefix_identical"] += res["prefix_identical"]
        t["resumed_identical"] += res["resumed_identical"]
        tallies["cells_lost"] += res["lost"]
        t["finished_first"] = t.get("finished_first", 0) + res["finished_first"]
        t["no_effect"] = t.get("no_effect", 0) + (not res["took_effect"])
        print(f"  kill {i + 1}/{n} ({name}, {res['signal']}): frames {res.get('frames')}, readable "
              f"{res['readable']}, identical {res['prefix_identical']}, resumed identical {res['resumed_identical']}",
              file=sys.stderr, flush=True)
        if not (res["readable"] and res["prefix_identical"] and res["resumed_identical"] and res["took_effect"]):
            log(f"kill #{i} ({name}): {res}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", type=int, default=1000)
    ap.add_argument("--kills", type=int, default=50)
    ap.add_argument("--run-share", type=float, default=0.5, help="share of loading configs also run")
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--log", default="stress_log.txt")
    ap.add_argument("--physics", action="store_true", help="the extreme-physics table instead (long)")
    ap.add_argument("--physics-t-end-h", type=float, default=3.0)
    ap.add_argument("--modes", default="quasi3d,full3d")
    ap.add_argument("--schemes", default="semi_implicit,euler,adaptive")
    ap.add_argument("--cases", default=None, help="with --physics: the cases (names of PHYSICS_CASES, ';'-separated)")
    ap.add_argument("--dts", default=None, help="with --physics: these dt (s, comma-separated) instead of the ladder")
    ap.add_argument("--steps-per-frame", type=int, default=100, help="with --dts: steps a frame (a chunk)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker()
        return 0
    if args.physics:
        import jax

        jax.config.update("jax_enable_x64", True)
        cases = args.cases.split(";") if args.cases else None
        unknown = sorted(set(cases or ()) - set(PHYSICS_CASES))
        if unknown:
            ap.error(f"--cases: unknown {unknown}; the cases are {sorted(PHYSICS_CASES)}")
        with open(args.log, "w") as logf:
            log = lambda m: (logf.write(m + "\n"), logf.flush())  # noqa: E731
            modes, schemes = args.modes.split(","), args.schemes.split(",")
            if args.dts:
                print(physics_at_dts(args.physics_t_end_h, modes, schemes, cases or list(PHYSICS_CASES),
                                     [float(x) for x in args.dts.split(",")], args.steps_per_frame, log))
            else:
                print(physics_table(args.physics_t_end_h, modes, schemes, log, cases))
        return 0
    os.environ.setdefault("BIOFILM_JAX_CACHE", os.path.join(tempfile.gettempdir(), "biofilm_jax_stress_cache"))
    import jax

    jax.config.update("jax_enable_x64", True)
    logf = open(args.log, "w")

    def log(msg):
        logf.write(msg.rstrip() + "\n\n")
        logf.flush()

    t0 = time.perf_counter()
    tallies = {"params": {}, "run": {}, "stability": {}, "files": {}, "cells_lost": 0,
               "kills": {"kills": 0, "readable": 0, "prefix_identical": 0, "resumed_identical": 0}}
    w = Worker()
    scratch = tempfile.mkdtemp(prefix="biofilm_jax_stress_")
    tempfile.tempdir = scratch  # every stage's folders in one, removed at the end
    try:
        config_stage(args.configs, args.seed, w, args.run_share, tallies, log)
        w.close()
        t1 = time.perf_counter()
        file_stage(tallies, log)
        t2 = time.perf_counter()
        kill_stage(args.kills, args.seed, tallies, log)
        t3 = time.perf_counter()
        disk = disk_full_trial(tempfile.mkdtemp(prefix="stress_disk_"))
        log(f"disk full: {disk}")
        t4 = time.perf_counter()
    finally:
        w.close()
        tempfile.tempdir = None
        shutil.rmtree(scratch, ignore_errors=True)
    tb = sum(t.get("traceback", 0) + t.get("hang", 0) + t.get("unnamed", 0)
             for t in (tallies["params"], tallies["run"], tallies["stability"], tallies["files"]))
    k = tallies["kills"]
    print(f"configs tried {args.configs}: params {tallies['params']}; run {tallies['run']}; "
          f"stability {tallies['stability']}  ({t1 - t0:.0f} s)")
    print(f"damaged files x commands: {tallies['files']}  ({t2 - t1:.0f} s)")
    print(f"kills {k['kills']} / files readable {k['readable']} / frames so far identical "
          f"{k['prefix_identical']} / resumes identical {k['resumed_identical']} / came after the run ended "
          f"{k.get('finished_first', 0)} / had no effect {k.get('no_effect', 0)}  ({t3 - t2:.0f} s)")
    print(f"disk full ({disk['how']}): {disk['outcome']}, file intact up to frame {disk.get('frames')}: "
          f"{disk.get('intact')}: {disk['stderr'].splitlines()[-1] if disk['stderr'] else ''}  ({t4 - t3:.0f} s)")
    print(f"cells lost {tallies['cells_lost']}; tracebacks/hangs/unnamed errors {tb}; wall {t4 - t0:.0f} s "
          f"(details: {args.log})")
    ok = (tb == 0 and tallies["cells_lost"] == 0 and k["readable"] == k["kills"] == k["resumed_identical"]
          and k.get("no_effect", 0) == 0 and disk["outcome"] == "clean" and disk.get("intact"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
