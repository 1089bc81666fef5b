"""Fig. 9 and Fig. 11 as the paper draws them (both cases, desired / PAC / optimised), and the table
of design numbers beside the paper's — computed, never typed in, except the paper's column."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .analysis import Z2d_system
from .loops import fi_channels, fi_loop, full_loop, full_loop_channels, open_loop_z1w1
from .model import DesiredAdmittance, Plant, Weights
from .norms import freqresp, singular_values
from .pipeline import design_controller, gains_from_json

CASES = {"case 1 (0.2 m, 0.2 b, 0.2 k)": (0.2, 0.2, 0.2), "case 2 (0.1 m, 0.5 b, 0.5 k)": (0.1, 0.5, 0.5)}
# the bound of eq. (20) besides the paper's 1.2: "reducing the given bound γ2 also brings down the
# maximum singular value" (section V.B); each an own order-3 synthesis of case 1
GAMMA2_VARIANTS = (1.05, 1.2, 2.0)


def _designs() -> dict:
    plant = Plant()
    out = {}
    for label, r in CASES.items():
        desired = DesiredAdmittance.from_ratios(plant, *r)
        out[label] = {ff: design_controller(plant, Weights(), desired, feedforward=ff) for ff in ("pac", "optimal")}
    out["own regulator"] = design_controller(plant, Weights(), DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2),
                                             regulator="synthesize")
    out["youla regulator"] = design_controller(plant, Weights(), DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2),
                                               regulator="youla")
    out["gamma2"] = {g: out["own regulator"] if g == 1.2 else
                     design_controller(plant, Weights(), DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2),
                                       regulator="synthesize", gamma2=g) for g in GAMMA2_VARIANTS}
    return out


def gamma2_curves(plant, weights, desired, designs: dict, w) -> dict[float, np.ndarray]:
    """γ2 -> σ_max(T̄_z1w1(jω)) of the loop with that γ2's regulator on."""
    return {g: singular_values(full_loop_channels(full_loop(plant, weights, desired, gains_from_json(d)), 3)["z1w1"],
                               w)[:, 0] for g, d in designs.items()}


def gamma2_figure(plant, weights, desired, designs: dict, f, w, path: Path) -> Path:
    """Fig. 11 for several γ2: each regulator's disturbance response with its bound as a line."""
    from ..display.plotting import save, subplots

    fig, ax = subplots(figsize=(8, 4))
    for (g, sv), colour in zip(gamma2_curves(plant, weights, desired, designs, w).items(), ("tab:green", "tab:red",
                                                                                           "tab:blue"), strict=True):
        d = designs[g]
        ax.semilogx(f, 20 * np.log10(sv), color=colour, lw=1,
                    label=f"γ2 = {g:g}: ‖T_z1w1‖∞ = {d['hinf_z1w1']:.3f}, μ2 = {d['mu2']:.4f}")
        ax.axhline(20 * np.log10(g), color=colour, lw=0.6, ls="--")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("σ_max(T̄_z1w1) (dB)")
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 11 for γ2 = {', '.join(f'{g:g}' for g in designs)}: own order-3 regulators, case 1 "
                 "(dashed: the bounds)", fontsize=10)
    return save(fig, path, (ax,))


def fmt(v) -> str:
    return "[" + " ".join(f"{x:.4f}" for x in np.ravel(v)) + "]"


def write_paper_figures(folder: Path) -> tuple[list[Path], list[list[str]]]:
    from ..display.plotting import save, subplots

    folder.mkdir(parents=True, exist_ok=True)
    plant, weights = Plant(), Weights()
    designs = _designs()
    w = np.logspace(-2, 3.5, 500)
    f = w / (2 * np.pi)
    files = []
    fig, (a1, a2) = subplots(2, 1, sharex=True, figsize=(8, 6.5))
    colours = {"case 1 (0.2 m, 0.2 b, 0.2 k)": "tab:blue", "case 2 (0.1 m, 0.5 b, 0.5 k)": "tab:red"}
    for label in CASES:
        col = colours[label]
        desired = DesiredAdmittance(**designs[label]["pac"]["desired"])
        zd = freqresp(Z2d_system(desired), w)[:, 0, 0]
        a1.semilogx(f, 20 * np.log10(np.abs(zd)), "k--", lw=1)
        a2.semilogx(f, np.degrees(np.angle(zd)), "k--", lw=1)
        for ff, style in (("pac", ":"), ("optimal", "-")):
            g = gains_from_json(designs[label][ff])
            z = freqresp(fi_channels(fi_loop(plant, weights, desired, g.K1, g.K2, g.K3), 3)["z2w2"], w)[:, 0, 0]
            a1.semilogx(f, 20 * np.log10(np.abs(z)), style, color=col, label=f"{label}, {ff}")
            a2.semilogx(f, np.degrees(np.angle(z)), style, color=col)
    a1.set_ylabel("|Z̄2| (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a2.axhline(90, color="grey", lw=0.6)
    a2.axhline(-90, color="grey", lw=0.6)
    a1.legend(fontsize=7)
    a1.set_title("Fig. 9(a): closed-loop admittance; dashed: desired")
    files.append(save(fig, folder / "paper_fig9a.png", (a1, a2)))

    fig, ax = subplots(figsize=(8, 4))
    label2 = "case 2 (0.1 m, 0.5 b, 0.5 k)"
    desired2 = DesiredAdmittance(**designs[label2]["pac"]["desired"])
    for ff, style in (("pac", ":"), ("optimal", "-")):
        g = gains_from_json(designs[label2][ff])
        ch = full_loop_channels(full_loop(plant, weights, desired2, g), 3)
        ax.semilogx(f, 20 * np.log10(singular_values(ch["uw2"], w)[:, 0]), style, color="tab:red", label=ff)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("σ(T̄_uw2) (dB)")
    ax.legend()
    ax.set_title("Fig. 9(b): control effort from the human torque, case 2")
    files.append(save(fig, folder / "paper_fig9b.png", (ax,)))

    fig, ax = subplots(figsize=(8, 4))
    d1 = designs["case 1 (0.2 m, 0.2 b, 0.2 k)"]["pac"]
    desired1 = DesiredAdmittance(**d1["desired"])
    ax.semilogx(f, 20 * np.log10(singular_values(open_loop_z1w1(plant, weights), w)[:, 0]), "k:", label="open loop")
    for name, d, style in (("LQG + feedforward", d1, "g--"), ("paper regulator (eq. 24)", d1, "r-"),
                           ("own order-3 regulator", designs["own regulator"], "b-"),
                           ("Youla regulator", designs["youla regulator"], "m-")):
        g = gains_from_json(d)
        ch = full_loop_channels(full_loop(plant, weights, desired1, g, regulator_on=name != "LQG + feedforward"), 3)
        ax.semilogx(f, 20 * np.log10(singular_values(ch["z1w1"], w)[:, 0]), style, lw=1, label=name)
    ax.axhline(20 * np.log10(1.2), color="grey", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("σ_max(T̄_z1w1) (dB)")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 11: disturbance to objective output (grey: γ2 = 1.2)")
    files.append(save(fig, folder / "paper_fig11.png", (ax,)))
    files.append(gamma2_figure(plant, weights, desired1, designs["gamma2"], f, w, folder / "paper_fig11_gamma2.png"))

    c1, c2 = designs["case 1 (0.2 m, 0.2 b, 0.2 k)"], designs["case 2 (0.1 m, 0.5 b, 0.5 k)"]

    def feedforward(d: dict) -> str:
        return f"{fmt(d['gains']['K2'])}, {d['gains']['K3']:.4f}"

    rows = [["quantity", "armcosim", "paper", "note"],
            ["μ1", f"{c1['pac']['mu1']:.4f}", "0.0148", "published K1, L"],
            ["K2, K3 PAC case 1", feedforward(c1['pac']), "[966.6743 42.4026], 4.0000", ""],
            ["K2, K3 PAC case 2", feedforward(c2['pac']), "[926.6743 13.4746], 9.0000", ""],
            ["K2, K3 eq. (19) case 1", feedforward(c1['optimal']),
             "[966.5966 42.3581], 3.9998", f"γ1 = {c1['optimal']['gamma1']:.5f}; flat directions"],
            ["K2, K3 eq. (19) case 2", feedforward(c2['optimal']),
             "[918.6723 13.8093], 5.4040", f"γ1 = {c2['optimal']['gamma1']:.5f}"],
            ["μ2, ‖T_z1w1‖∞ (paper regulator)", f"{c1['pac']['mu2']:.4f}, {c1['pac']['hinf_z1w1']:.4f}", "0.1893, 1.19",
             "the paper's 1.19 is a value at the bound 1.2"],
            ["μ2, ‖T_z1w1‖∞ (own order 3)",
             f"{designs['own regulator']['mu2']:.4f}, {designs['own regulator']['hinf_z1w1']:.4f}", "—", ""],
            ["μ2, ‖T_z1w1‖∞ (Youla, 12 terms)",
             f"{designs['youla regulator']['mu2']:.4f}, {designs['youla regulator']['hinf_z1w1']:.4f}", "—",
             "convex over Q: below the paper's μ2 at the same γ2"],
            ["ESO Lx, Lw", f"{fmt(c1['pac']['comparison']['eso_Lx'])}, {c1['pac']['comparison']['eso_Lw']:.4g}",
             "[370.96 4.51e4], 2.38e6", "poles all at −40π"]]
    return files, rows
