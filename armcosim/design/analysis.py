"""Analysis that proves a design: stability (eq. 22), norms of each channel, passivity, and the
frequency data of Fig. 9 and Fig. 11, as data and as plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .loops import Gains, fi_channels, fi_loop, full_loop, full_loop_channels, open_loop_z1w1
from .model import DesiredAdmittance, Plant, Weights
from .norms import freqresp, h2_norm, hinf_norm, singular_values
from .passivity import positive_real

OMEGA = np.logspace(-2, 4, 600)


def analyse(plant: Plant, weights: Weights, desired: DesiredAdmittance, g: Gains) -> dict:
    """Every number the design is judged by."""
    nz = weights.c11.shape[0]
    full = full_loop(plant, weights, desired, g)
    ch = full_loop_channels(full, nz)
    nominal = full_loop_channels(full_loop(plant, weights, desired, g, regulator_on=False), nz)
    fi = fi_channels(fi_loop(plant, weights, desired, g.K1, g.K2, g.K3), nz)
    eig = np.linalg.eigvals(full.A)
    pr = positive_real(ch["z2w2"])
    return {
        "stable": bool(np.all(eig.real < 0)),
        "closed_loop_poles_max_real": float(eig.real.max()),
        "observer_poles": [complex_str(x) for x in np.linalg.eigvals(plant.A - g.L @ plant.C3)],
        "state_feedback_poles": [complex_str(x) for x in np.linalg.eigvals(plant.A + plant.B @ g.K1)],
        "regulator_poles": [complex_str(x) for x in np.linalg.eigvals(g.Af)],
        "regulator_stable": bool(is_stable_matrix(g.Af)),
        "mu1": h2_norm(nominal["z1w0"]),
        "mu2": h2_norm(ch["z1w0"]),
        "gamma1": hinf_norm(fi["z1w2"]).gamma,
        "hinf_z1w1": hinf_norm(ch["z1w1"]).gamma,
        "hinf_z1w1_without_regulator": hinf_norm(nominal["z1w1"]).gamma,
        "hinf_z1w1_open_loop": hinf_norm(open_loop_z1w1(plant, weights)).gamma,
        "hinf_uw2": hinf_norm(ch["uw2"]).gamma,
        "passive": pr.passive,
        "passivity_reason": pr.reason,
        "hinf_Z2_minus_Z2d": float(hinf_norm(_diff(fi["z2w2"], Z2d_system(desired))).gamma),
        "regulator_independent_admittance": float(hinf_norm(_diff(ch["z2w2"], fi["z2w2"])).gamma),
    }


def is_stable_matrix(A: np.ndarray) -> bool:
    """Are all eigenvalues of A in the open left half plane (an empty A: yes)?"""
    return A.size == 0 or bool(np.all(np.linalg.eigvals(A).real < 0))


def complex_str(x: complex) -> str:
    """A pole as short text (its imaginary part only when it has one)."""
    return f"{x.real:.6g}{x.imag:+.6g}j" if abs(x.imag) > 0 else f"{x.real:.6g}"


def _diff(a, b):
    import control as ct

    return ct.parallel(a, ct.ss(b.A, b.B, -b.C, -b.D))


def Z2d_system(desired: DesiredAdmittance):
    """The desired admittance (8) from torque to velocity, as a state-space system."""
    import control as ct

    return ct.ss(desired.Ad, desired.Bd, np.array([[0.0, 1.0]]), 0)


def Z2d_error(plant, weights, desired, g: Gains) -> float:
    """‖Z̄2 − Z2d‖∞: zero (to rounding) exactly when the PAC condition (13) holds."""
    fi = fi_channels(fi_loop(plant, weights, desired, g.K1, g.K2, g.K3), weights.c11.shape[0])
    return float(hinf_norm(_diff(fi["z2w2"], Z2d_system(desired))).gamma)


def frequency_data(plant, weights, desired, g: Gains, omega: np.ndarray = OMEGA) -> dict:
    """Bode data of Z̄2 and Z2d (Fig. 9a), σ(T_uw2) (Fig. 9b), σ(T_z1w1) with/without regulator (Fig. 11)."""
    nz = weights.c11.shape[0]
    ch = full_loop_channels(full_loop(plant, weights, desired, g), nz)
    nom = full_loop_channels(full_loop(plant, weights, desired, g, regulator_on=False), nz)
    z2 = freqresp(ch["z2w2"], omega)[:, 0, 0]
    z2d = freqresp(Z2d_system(desired), omega)[:, 0, 0]
    return {
        "omega": omega,
        "Z2_mag_db": 20 * np.log10(np.abs(z2)),
        "Z2_phase_deg": np.degrees(np.angle(z2)),
        "Z2d_mag_db": 20 * np.log10(np.abs(z2d)),
        "Z2d_phase_deg": np.degrees(np.angle(z2d)),
        "sigma_uw2_db": 20 * np.log10(singular_values(ch["uw2"], omega)[:, 0]),
        "sigma_z1w1_db": 20 * np.log10(singular_values(ch["z1w1"], omega)[:, 0]),
        "sigma_z1w1_nominal_db": 20 * np.log10(singular_values(nom["z1w1"], omega)[:, 0]),
        "sigma_z1w1_open_db": 20 * np.log10(singular_values(open_loop_z1w1(plant, weights), omega)[:, 0]),
    }


def write_plots(data: dict, folder: Path, title: str = "") -> list[Path]:
    """Fig. 9- and Fig. 11-shaped PNGs plus the data as CSV."""
    from ..display.plotting import save, subplots

    folder.mkdir(parents=True, exist_ok=True)
    w = data["omega"] / (2 * np.pi)
    out = []
    fig, (a1, a2) = subplots(2, 1, sharex=True, figsize=(7, 6))
    a1.semilogx(w, data["Z2d_mag_db"], "k--", label="desired $Z_{2d}$")
    a1.semilogx(w, data["Z2_mag_db"], "r", label=r"closed loop $\bar Z_2$")
    a1.set_ylabel("magnitude (dB)")
    a1.legend()
    a2.semilogx(w, data["Z2d_phase_deg"], "k--")
    a2.semilogx(w, data["Z2_phase_deg"], "r")
    a2.axhline(90, color="grey", lw=0.8)
    a2.axhline(-90, color="grey", lw=0.8)
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    fig.suptitle(f"Fig. 9(a) admittance {title}")
    out.append(save(fig, folder / "fig9a_admittance.png", (a1, a2), dpi=120))
    fig, ax = subplots(figsize=(7, 4))
    ax.semilogx(w, data["sigma_uw2_db"], "b")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"$\sigma(\bar T_{uw_2})$ (dB)")
    ax.set_title(f"Fig. 9(b) control effort from the human torque {title}")
    out.append(save(fig, folder / "fig9b_sigma_uw2.png", (ax,), dpi=120))
    fig, ax = subplots(figsize=(7, 4))
    ax.semilogx(w, data["sigma_z1w1_open_db"], "k:", label="open loop (plant)")
    ax.semilogx(w, data["sigma_z1w1_nominal_db"], "g--", label="LQG + feedforward")
    ax.semilogx(w, data["sigma_z1w1_db"], "r", label="with robust regulator")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"$\sigma_{max}(\bar T_{z_1w_1})$ (dB)")
    ax.legend()
    ax.set_title(f"Fig. 11 disturbance to objective output {title}")
    out.append(save(fig, folder / "fig11_sigma_z1w1.png", (ax,), dpi=120))
    keys = [k for k in data if k != "omega"]
    csv = folder / "frequency_data.csv"
    np.savetxt(csv, np.column_stack([data["omega"]] + [data[k] for k in keys]), delimiter=",",
               header="omega_rad_s," + ",".join(keys), comments="")
    out.append(csv)
    return out
