"""The one-rotor spin-up evidence: steady-spin family, basins and reachable yaw rate, with figures and markdown.

:func:`evidence_section` computes the steady-spin family (:mod:`analysis.spinup.family`), the basins of
its stable members (:mod:`analysis.spinup.basins`) and the yaw rate reachable from rest
(:mod:`analysis.spinup.reach`), writes them as ``.npz`` + ``.meta.json`` and PNG figures, and returns a
markdown findings section for reports and ``relaxhover spinup-evidence``. The physics is described in
``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.spinup.basins import spin_basins
from analysis.spinup.family import SpinFamily, steady_spin_family
from analysis.spinup.reach import reachable_yaw

__all__ = ["evidence_section"]


def evidence_section(
    out_dir, vehicle="minnie", gyro_sign="physical", damping=None, quick=False, *, failed=(2, 3, 4), jit=True
):
    """Compute the family, basins and reachable yaw rate; write npz + PNG files; return markdown.

    Parameters
    ----------
    out_dir : path
        Folder for ``spin_family.npz``, ``spin_basins.npz``, ``reachable_yaw.npz`` and the PNGs (created).
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override, N m s/rad (body FRD axes); default the vehicle file's.
    quick : bool
        Coarser basin grid and a narrower beam.
    failed : tuple of int
        1-based failed motors (all but one).
    jit : bool
        Compile the time steps of the basins and the beam search with gcc (CasADi VM fallback).

    Returns
    -------
    markdown : str
        A findings section (tables refer to the figures by file name).
    figures : list of pathlib.Path
        The PNG files written.
    summary : dict
        Fold, stability limit, basin thresholds, reachable yaw rates (JSON-ready).
    """
    from matplotlib.figure import Figure

    from analysis.spinup.plots import plot_basins, plot_family, plot_reachable
    from relaxhover.plotting import save_png

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fam = steady_spin_family(vehicle, failed, gyro_sign, damping)
    lo, hi = fam.stable_branch()
    d_lo = float(fam.duty[lo])
    duties = [d for d in (0.14, 0.2, 0.3, 0.45) if fam.duty[lo : hi + 1].min() <= d <= fam.duty[lo : hi + 1].max()]
    if quick:
        bas = spin_basins(
            fam,
            duties,
            r0=np.linspace(-30, 0, 16),
            p0=np.linspace(-30, 30, 7),
            q0=np.linspace(-30, 30, 7),
            duration=12.0,
            jit=jit,
        )
        reach = reachable_yaw(vehicle, failed, gyro_sign, fam.meta["damping"], horizon=10.0, width=300, jit=jit)
    else:
        bas = spin_basins(
            fam, duties, r0=np.linspace(-30, 0, 31), p0=np.linspace(-30, 30, 13), q0=np.linspace(-30, 30, 13), jit=jit
        )
        reach = reachable_yaw(vehicle, failed, gyro_sign, fam.meta["damping"], horizon=10.0, width=1000, jit=jit)
    fam.to_npz(out / "spin_family.npz")
    bas.to_npz(out / "spin_basins.npz")
    reach.to_npz(out / "reachable_yaw.npz")
    figs = []
    fig = Figure(figsize=(20, 4.5))
    axs = fig.subplots(1, 4)
    plot_family(fam, "r", axs[0])
    plot_family(fam, "p", axs[1])
    plot_family(fam, "q", axs[2])
    plot_family(fam, "max_real", axs[3])
    axs[3].set_ylim(-3, 3)
    fig.suptitle(f"steady-spin family, {fam.meta['vehicle']}, {gyro_sign} sign")
    fig.tight_layout()
    figs.append(save_png(fig, out / "spin_family.png", dpi=110))
    r_show = [0.0, -4.0, -8.0, -12.0]
    fig = Figure(figsize=(4 * len(r_show), 4))
    axs = fig.subplots(1, len(r_show))
    d0 = 0
    for ax, rv in zip(axs, r_show, strict=True):
        plot_basins(bas, d0, rv, ax)
    fig.suptitle("initial rates that converge under the constant duty (green), rotor at the steady speed")
    fig.tight_layout()
    figs.append(save_png(fig, out / "spin_basins.png", dpi=110))
    fig = Figure(figsize=(7, 4))
    plot_reachable(reach, bas, fam, fig.subplots())
    fig.tight_layout()
    figs.append(save_png(fig, out / "reachable_yaw.png", dpi=110))
    lim = fam.stability_limit()
    thr = [
        {
            "duty": float(bas.duty[d]),
            "r": float(bas.target[d, 2]),
            "w": float(bas.target[d, 3]),
            "r0_pq0": bas.threshold(d),
            "r0_pq_steady": bas.threshold(d, bas.target[d, 0], bas.target[d, 1]),
            "fraction": float(bas.converged[d].mean()),
        }
        for d in range(len(bas.duty))
    ]
    times = [t for t in (1.0, 2.0, 5.0, 10.0) if t <= reach.t[-1] + 1e-9]
    summary = {
        "vehicle": fam.meta["vehicle"],
        "gyro_sign": gyro_sign,
        "damping": fam.meta["damping"],
        "target": {"omega": fam.meta["target_omega"], "duty": fam.meta["target_duty"]},
        "fold": None
        if not np.isfinite(fam.fold_duty)
        else {
            "p": float(fam.fold[0]),
            "q": float(fam.fold[1]),
            "r": float(fam.fold[2]),
            "w": float(fam.fold[3]),
            "duty": fam.fold_duty,
        },
        "stability_limit": None if lim is None else {"r": float(lim[0][2]), "w": float(lim[0][3]), "duty": lim[1]},
        "stable_duty_range": [d_lo, float(fam.duty[hi])],
        "rest_branch": _rest_summary(fam),
        "basins": thr,
        "reachable": [{"t": t, "r_any": reach.at(t)[0], "r_bounded": reach.at(t)[1]} for t in times],
        "pq_bound": reach.meta["pq_bound"],
        "quick": bool(quick),
    }
    md = _markdown(summary, [f.name for f in figs])
    return md, figs, summary


def _rest_summary(fam: SpinFamily):
    m = fam.branch == 1
    if not m.any():
        return None
    st = fam.stable[m]
    return {
        "duty_max": float(fam.duty[m].max()),
        "all_stable": bool(st.all()),
        "r_range": [float(fam.x[m, 2].min()), float(fam.x[m, 2].max())],
        "omega_max": float(np.linalg.norm(fam.x[m, :3], axis=1).max()),
    }


def _markdown(s: dict, figs) -> str:
    lines = [
        f"### One-rotor steady spins ({s['vehicle']}, {s['gyro_sign']} gyro sign, "
        f"Gamma = {s['damping'][2]:g} N m s/rad)",
        "",
    ]
    f = s["fold"]
    if f is None:
        lines.append("The steady-spin family has no fold in duty between the relaxed hover and rest.")
    else:
        lines.append(
            f"The steady-spin family folds at duty {f['duty']:.4f} (r = {f['r']:.2f} rad/s, "
            f"w = {f['w']:.1f} rad/s, p = {f['p']:.2f} rad/s)."
        )
    if s["stability_limit"] is not None:
        lm = s["stability_limit"]
        lines.append(
            f"It is stable from the relaxed hover (duty {s['target']['duty']:.3f}) down to duty "
            f"{lm['duty']:.4f} (r = {lm['r']:.2f} rad/s, w = {lm['w']:.0f} rad/s), where it loses "
            "stability; no quasi-static duty ramp connects rest to the relaxed hover."
        )
    rb = s.get("rest_branch")
    if rb is not None:
        r_lo, r_hi = (round(v, 1) + 0.0 for v in rb["r_range"])
        lines.append(
            f"The branch of steady spins through rest reaches duty {rb['duty_max']:.2f}"
            f"{' and is stable all the way' if rb['all_stable'] else ''}: a flat spin, |Omega| up to "
            f"{rb['omega_max']:.0f} rad/s, with r only between {r_lo:.1f} and {r_hi:.1f} rad/s. Slow duty "
            "changes from rest follow it, not the relaxed-hover branch."
        )
    lines += [
        "",
        "| duty | steady r [rad/s] | converges from r0 <= (p0 = q0 = 0) | (p0, q0 at the steady values) "
        "| share of the grid |",
        "|---|---|---|---|---|",
    ]
    for b in s["basins"]:
        lines.append(
            f"| {b['duty']:.3f} | {b['r']:.1f} | {b['r0_pq0']:.0f} | {b['r0_pq_steady']:.0f} | "
            f"{100 * b['fraction']:.0f} % |"
        )
    lines += [
        "",
        f"| horizon from rest | most negative r found, any p, q | with abs(p), abs(q) <= {s['pq_bound']:g} |",
        "|---|---|---|",
    ]
    for r in s["reachable"]:
        lines.append(f"| {r['t']:g} s | {r['r_any']:.1f} | {r['r_bounded']:.1f} |")
    lines += [
        "",
        "Reachable yaw rates come from a bounded beam search: they bound the reachable set from inside only.",
        "",
    ]
    lines += [f"![{n}]({n})" for n in figs]
    return "\n".join(lines) + "\n"
