"""The sweep results of docs/sweeps.md, one command each (runs or resumes the sweeps, then plots).

    python benchmarks/sweep_figures.py l0   [--dir DIR] [--seeds 4] [--out docs/sweep_l0.png]
    python benchmarks/sweep_figures.py fig2 [--dir DIR] [--seeds 3] [--out docs/sweep_fig2.png]

``l0``: the quasi-3D default config, ℓ0 = 0.5 … 2.6 μm × seeds, 10 h (`biofilm-jax sweep`);
the onset time and final vertical fraction against ℓ0 (mean ± seed s.d.) beside the
single-cell thresholds of `models.stability` at the same lengths: the piston threshold
p_t (S35, pN/μm) and the peeling threshold τ_t (S38–S42, pN·μm) of a newborn (ℓ = ℓ0) and
of a dividing cell (ℓ = ℓ_div = 2ℓ0 + 2R).

``fig2``: Supplementary Fig. 2 — full 3D (configs/full3d.toml, η0 = 20 Pa·s) at
η0/η1 = 1e-5, 1e-4, 1e-3, 1e-2 and the quasi-3D model (configs/default.toml, η1 = 2e5 Pa·s)
at η0/η1 = 1e-4 (the full-3D default's ratio) and 1e-2 (the quasi-3D default), all to
250 min: P(|n_z|) of the surface-adhered cells of the last frame (mean ± seed s.d.), the
vertical fraction and the width of the vertical peak, and a rendered colony (seed 0) per
case.  Prints the table it plots.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from biofilm_jax.analysis import pnz_histogram, surface_cells
from biofilm_jax.analysis.sweep import seed_statistics, sweep_rows
from biofilm_jax.io import RunFile
from biofilm_jax.sim.sweep import simulate_batch, sweep_members
from biofilm_jax.viz import pyplot

L0S = (0.5, 0.75, 1.0, 1.5, 2.0, 2.6)
ETA_RATIOS = (1e-5, 1e-4, 1e-3, 1e-2)


def run_sweep(config, grid, seeds, out, overrides=()):
    t0 = time.perf_counter()
    res = simulate_batch(sweep_members(config, grid, seeds, overrides), out)
    print(f"{out}: {len(res.members)} members in {time.perf_counter() - t0:.0f} s; failures: {res.failures or 'none'}")
    return res


def thresholds_at(lengths):
    import jax

    jax.config.update("jax_enable_x64", True)
    from biofilm_jax.models.stability import stability_rows
    from biofilm_jax.params import default_params

    rows = stability_rows(list(lengths), default_params("quasi3d"))
    return [r["p_t"] for r in rows], [r["tau_t"] for r in rows]


def l0_figure(args):
    res = run_sweep("configs/default.toml", {"params.l0_um": list(L0S)}, args.seeds, os.path.join(args.dir, "l0"))
    rows = sweep_rows(res)
    stats = seed_statistics(rows, "l0_um")
    R = 0.8
    l0 = np.asarray(L0S)
    p_new, tau_new = thresholds_at(l0)
    p_div, tau_div = thresholds_at(2 * l0 + 2 * R)
    print(f"{'l0 um':>6} {'onset h':>14} {'n':>3} {'final vert':>14} {'p_t(l0)':>9} {'p_t(ldiv)':>10} "
          f"{'tau_t(l0)':>10} {'tau_t(ldiv)':>11}")
    for i, v in enumerate(stats["value"]):
        on, fv = stats["t_onset_h"], stats["vertical_fraction"]
        f = lambda x: "—" if x is None else f"{x:.3g}"  # noqa: E731
        print(f"{v:>6g} {on['mean'][i]:>7.2f} ± {on['sd'][i]:<5.2f}{on['n'][i]:>3} {fv['mean'][i]:>7.3f} ± "
              f"{fv['sd'][i]:<5.3f}{f(p_new[i]):>9} {f(p_div[i]):>10} {f(tau_new[i]):>10} {f(tau_div[i]):>11}")
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.9))
    for a, metric, label in ((ax[0], "t_onset_h", "onset time (h)"), (ax[1], "vertical_fraction",
                                                                     "vertical fraction at 10 h")):
        a.plot([r["l0_um"] for r in rows if r[metric] is not None],
               [r[metric] for r in rows if r[metric] is not None], "o", color="0.65", ms=4, label="members")
        s = stats[metric]
        a.errorbar(stats["value"], s["mean"], yerr=np.nan_to_num(s["sd"]), color="C3", marker="s", capsize=3,
                   label="mean ± seed s.d.")
        a.set_xlabel("ℓ0 (μm)")
        a.set_ylabel(label)
        a.legend(fontsize=8)
    none = lambda xs: [np.nan if x is None else x for x in xs]  # noqa: E731
    ax[2].plot(l0, none(p_new), "o-", label="p_t, ℓ = ℓ0 (pN/μm)")
    ax[2].plot(l0, none(p_div), "s-", label="p_t, ℓ = ℓ_div (pN/μm)")
    t2 = ax[2].twinx()
    t2.plot(l0, none(tau_new), "^--", color="C2", label="τ_t, ℓ = ℓ0")
    t2.plot(l0, none(tau_div), "v--", color="C4", label="τ_t, ℓ = ℓ_div")
    t2.set_ylabel("τ_t (pN·μm)")
    ax[2].set_xlabel("ℓ0 (μm)")
    ax[2].set_ylabel("p_t (pN/μm)")
    ax[2].legend(fontsize=7, loc="upper left")
    t2.legend(fontsize=7, loc="lower right")
    ax[2].set_title("single-cell thresholds (S35, S38–S42)", fontsize=9)
    fig.suptitle(f"quasi-3D colonies, ℓ0 sweep, {args.seeds} seeds each, 10 h", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out or "docs/sweep_l0.png", dpi=110)


def _surface_nz(path):
    f = RunFile(path).frame(-1)
    return np.abs(f["n"][:, 2])[surface_cells(f["r"], f["n"], f["l"], 0.8)]


def _case_stats(paths):
    """P(|n_z|) of each member's surface cells (20 bins), their vertical fraction and the
    width of the vertical peak: the mean of 1 − |n_z| over vertical cells (|n_z| > 0.5)."""
    dens, frac, width = [], [], []
    for p in paths:
        nz = _surface_nz(p)
        d, _, edges = pnz_histogram(np.c_[np.zeros((len(nz), 2)), nz], bins=20)
        dens.append(d)
        frac.append(float(np.mean(nz > 0.5)) if len(nz) else np.nan)
        width.append(float(np.mean(1 - nz[nz > 0.5])) if np.any(nz > 0.5) else np.nan)
    return np.asarray(dens), edges, np.asarray(frac), np.asarray(width)


def _ms(x):
    x = np.asarray(x, float)[np.isfinite(x)]
    return "—" if not len(x) else f"{x.mean():.3f} ± {x.std(ddof=1) if len(x) > 1 else float('nan'):.3f}"


def fig2_figure(args):
    from biofilm_jax.viz.render import render_frame

    full = run_sweep("configs/full3d.toml", {"params.eta1_Pa_s": [20.0 / r for r in ETA_RATIOS]}, args.seeds,
                     os.path.join(args.dir, "fig2_full3d"))
    end = f"run.t_end_h={250 / 60!r}"
    # quasi-3D at the full-3D ratio needs the full-3D step: at dt = 2 s cells that are about
    # to detach move more than 2R in one step (η0 = 20 Pa·s) and the members stop
    slow = run_sweep("configs/default.toml", {"params.eta0_over_eta1": [1e-4]}, args.seeds,
                     os.path.join(args.dir, "fig2_quasi3d_1e-4"), [end, "run.dt_s=0.2"])
    quasi = run_sweep("configs/default.toml", {"params.eta0_over_eta1": [1e-2]}, args.seeds,
                      os.path.join(args.dir, "fig2_quasi3d_1e-2"), [end])
    k = args.seeds
    cases = [(f"full 3D, η0/η1 = {r:g}", full.paths[i * k:(i + 1) * k], full.failures)
             for i, r in enumerate(ETA_RATIOS)]
    cases += [("quasi-3D, η0/η1 = 1e-4", slow.paths, slow.failures), ("quasi-3D, η0/η1 = 0.01", quasi.paths,
                                                                        quasi.failures)]
    plt = pyplot()
    fig, ax = plt.subplots(2, len(cases), figsize=(3.3 * len(cases), 6.6))
    print(f"{'case (250 min)':<26} {'seeds':>5} {'surface cells':>14} {'vertical fraction':>18} "
          f"{'peak width <1-|n_z|>':>21}")
    for j, (label, paths, failures) in enumerate(cases):
        ok = [p for p in paths if os.path.basename(p)[:-3] not in failures and RunFile(p).times[-1] >= 250 * 60 - 1]
        if not ok:
            ax[0, j].set_title(f"{label}\n(no member reached 250 min)", fontsize=8)
            continue
        d, edges, frac, width = _case_stats(ok)
        mid = 0.5 * (edges[1:] + edges[:-1])
        ax[0, j].bar(mid, d.mean(0), width=0.045, yerr=d.std(0, ddof=1) if len(d) > 1 else None, color="C3",
                     alpha=0.75, capsize=1.5, error_kw={"lw": 0.8})
        ax[0, j].set_title(f"{label}\n{len(ok)} seeds; vertical {_ms(frac)}", fontsize=8)
        ax[0, j].set_xlabel("|n_z|")
        ax[0, j].set_ylim(0, 20)
        n_surf = np.mean([len(_surface_nz(p)) for p in ok])
        print(f"{label:<26} {len(ok):>5} {n_surf:>14.0f} {_ms(frac):>18} {_ms(width):>21}")
        render_frame(RunFile(ok[0]).frame(-1), 0.8, None, ax=ax[1, j], title=f"seed 0, {label}")
        ax[1, j].title.set_fontsize(7)
    ax[0, 0].set_ylabel("P(|n_z|), surface-adhered cells")
    fig.tight_layout()
    fig.savefig(args.out or "docs/sweep_fig2.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("which", choices=("l0", "fig2"))
    ap.add_argument("--dir", default="sweeps", help="where the sweeps' run files go (resumed if there)")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--out", default=None, help="the figure (PNG)")
    args = ap.parse_args()
    if args.seeds is None:
        args.seeds = 4 if args.which == "l0" else 3
    (l0_figure if args.which == "l0" else fig2_figure)(args)


if __name__ == "__main__":
    main()
