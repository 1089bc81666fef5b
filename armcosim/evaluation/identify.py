"""The admittance identified from a run: τ → θ̇ at the excited frequencies, beside the design.

The human torque of such a run is a multisine (or a sine); after a settling time the logged τ and θ̇
are projected by least squares onto sin/cos at each excited frequency, which gives the frequency
response there without windowing or leakage assumptions. The design attached to the log gives the
closed-loop Z̄2 (Fig. 5, eq. 12) and the desired Z2d to compare with; the gap is reported in dB and
degrees and drawn as a Bode plot.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import RunLog
from .metrics import check_setting, log_scenario


def excited_frequencies(log: RunLog) -> np.ndarray:
    """The frequencies a log's multisine injection excites (from the scenario it carries)."""
    sc = log_scenario(log)
    for inj in sc.injections if sc else []:
        for term in inj.terms:
            if term.kind == "multisine":
                return np.asarray(term.spec["frequencies"], dtype=float)
            if term.kind == "sine":
                return np.array([float(term.spec["frequency"])])
    raise ArmcosimError("this log's scenario has no sine or multisine input to identify from")


def response_at(t: np.ndarray, x: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Complex amplitudes of x at freqs (Hz), by least squares on [cos, sin] columns plus an offset."""
    cols = [np.ones_like(t)]
    for f in freqs:
        cols += [np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), x, rcond=None)
    return coef[1::2] - 1j * coef[2::2]


def identify(log: RunLog, settle: float | None = None) -> dict:
    """The port admittance measured from a log at the excited frequencies, after ``settle`` s, beside the desired
    one."""
    settle = float(check_setting(log, "identify_settle")) if settle is None else settle
    tau_ref = check_setting(log, "port_torque")
    vel_ref = check_setting(log, "port_velocity")
    t = log.time(tau_ref.split(".")[0])
    m = t >= settle
    if m.sum() < 100:
        raise ArmcosimError(f"too few samples after the settling time {settle} s to identify the admittance")
    freqs = excited_frequencies(log)
    G = response_at(t[m], log.signal(vel_ref)[m], freqs) / response_at(t[m], log.signal(tau_ref)[m], freqs)
    out = {"frequency_hz": freqs, "identified": G}
    design = next(iter(log.design.values()), None)
    if design is not None:
        from ..design.loops import fi_channels, fi_loop
        from ..design.model import DesiredAdmittance, Plant, Weights
        from ..design.norms import freqresp
        from ..design.pipeline import gains_from_json

        plant = Plant(**design["plant"])
        desired = DesiredAdmittance(**design["desired"])
        g = gains_from_json(design)
        params = {}
        try:
            params = __import__("json").loads(log.info.get("parameters", "{}"))
        except ValueError:
            pass
        K2 = g.K2.copy()
        K3 = g.K3
        for key, value in params.items():  # parameter overrides of the run apply to the comparison too
            if key.endswith(".K2[1]"):
                K2[0, 0] = float(value)
            elif key.endswith(".K2[2]"):
                K2[0, 1] = float(value)
            elif key.endswith(".K3"):
                K3 = float(value)
        w = 2 * np.pi * freqs
        z2 = freqresp(fi_channels(fi_loop(plant, Weights(), desired, g.K1, K2, K3), 3)["z2w2"], w)[:, 0, 0]
        s = 1j * w
        z2d = s / (desired.md * s**2 + desired.bd * s + desired.kd)
        out.update({"Z2": z2, "Z2d": z2d,
                    "gap_db": 20 * np.log10(np.abs(G / z2)), "gap_deg": np.degrees(np.angle(G / z2)),
                    "gap_to_desired_db": 20 * np.log10(np.abs(G / z2d))})
    return out


def bode_figure(data: dict, path: Path, title: str) -> Path:
    """The identified admittance as a Bode plot (magnitude and phase) against the desired, saved to ``path``."""
    from ..display.plotting import plain_log_ticks, save, subplots

    f = data["frequency_hz"]
    fig, (a1, a2) = subplots(2, 1, sharex=True, figsize=(7, 6))
    a1.semilogx(f, 20 * np.log10(np.abs(data["identified"])), "ro", label="identified from the log")
    if "Z2" in data:
        a1.semilogx(f, 20 * np.log10(np.abs(data["Z2"])), "b-", label=r"design $\bar Z_2$")
        a1.semilogx(f, 20 * np.log10(np.abs(data["Z2d"])), "k--", label="desired $Z_{2d}$")
        a2.semilogx(f, np.degrees(np.angle(data["Z2"])), "b-")
        a2.semilogx(f, np.degrees(np.angle(data["Z2d"])), "k--")
    a2.semilogx(f, np.degrees(np.angle(data["identified"])), "ro")
    a1.set_ylabel("|θ̇/τ| (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    plain_log_ticks(a2)
    a1.legend()
    if "gap_db" in data:
        a1.set_title(f"{title}\nmax gap to Z̄2: {np.max(np.abs(data['gap_db'])):.3f} dB")
    return save(fig, path, (a1, a2))
