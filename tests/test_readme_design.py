"""The README's design table and notes, recomputed (section V.A–B): each number must round to
the README's figure at the README's precision (see readme_numbers.py)."""

from __future__ import annotations

import numpy as np
import pytest
from readme_numbers import check, readme_text

from armcosim.design.comparison_laws import eso_gains
from armcosim.design.feedforward import design_optimal, design_pac, evaluate
from armcosim.design.lqg import PAPER_K1, PAPER_L, design_lqg
from armcosim.design.model import DesiredAdmittance, Plant, Weights
from armcosim.design.pipeline import design_controller
from armcosim.design.regulator import (
    paper_regulator,
    smallest_gamma2,
    synthesize_regulator,
    youla_regulator,
)

PLANT, WEIGHTS = Plant(), Weights()
CASE1 = DesiredAdmittance.from_ratios(PLANT, 0.2, 0.2, 0.2)
CASE2 = DesiredAdmittance.from_ratios(PLANT, 0.1, 0.5, 0.5)


@pytest.fixture(scope="module")
def own3():
    return synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=3, gamma2=1.2, seed=0)


def test_lqg_rows():
    paper, exact = design_lqg(PLANT, WEIGHTS, "paper"), design_lqg(PLANT, WEIGHTS, "optimal")
    check(r"published K1, L / exact Riccati K1, L\) \| {n} / {n} \|", paper.mu1, exact.mu1)
    k1 = np.ravel(exact.K1)
    dev = np.abs(k1 / np.ravel(PAPER_K1) - 1) * 100
    check(r"K1 exact Riccati \| \[{n} {n}\] \({n} % / {n} % from", k1[0], k1[1], dev[0], dev[1])


def test_pac_rows_and_exact_rendering():
    for case, name in ((CASE1, "1"), (CASE2, "2")):
        ff = design_pac(PLANT, WEIGHTS, case, PAPER_K1)
        check(rf"PAC case {name}: K2, K3 \| \[{{n}} {{n}}\], {{n}} \|", *np.ravel(ff.K2), ff.K3)
    gap = design_controller(PLANT, WEIGHTS, CASE1)["analysis"]["hinf_Z2_minus_Z2d"]
    assert gap < 1e-13  # README: 1.3e−15 (rounding only)


def test_eq19_rows():
    one = design_optimal(PLANT, WEIGHTS, CASE1, PAPER_K1)
    paper1, _ = evaluate(PLANT, WEIGHTS, CASE1, PAPER_K1, np.array([[966.5966, 42.3581]]), 3.9998)
    check(r"eq\. \(19\) case 1: γ1 \(K3\) \| {n} \({n}\) \| γ1 at the paper's gains {n} ", one.gamma1, one.K3, paper1)
    two = design_optimal(PLANT, WEIGHTS, CASE2, PAPER_K1)
    paper2, _ = evaluate(PLANT, WEIGHTS, CASE2, PAPER_K1, np.array([[918.6723, 13.8093]]), 5.4040)
    check(r"eq\. \(19\) case 2: γ1 \(K2, K3\) \| {n} \(\[{n} {n}\], {n}\) \| γ1 at the paper's gains {n} ",
          two.gamma1, *np.ravel(two.K2), two.K3, paper2)


def test_regulator_rows_and_the_within_a_tenth_of_a_percent_claim(own3):
    paper = paper_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L)
    check(r"paper regulator \(eq\. 24\): μ2, ‖T_z1w1‖∞ \| {n}, {n} \|", paper.mu2, paper.hinf_z1w1)
    check(r"own order-3 regulator \(`--regulator synthesize`\): μ2, ‖T_z1w1‖∞, time \| {n}, {n},",
          own3.mu2, own3.hinf_z1w1)
    (within,) = readme_text(r"The paper's order-3 regulator \([\d.]+\) is within {n} % of our order-3 optimum")
    assert 0 <= (paper.mu2 / own3.mu2 - 1) * 100 <= float(within)
    youla = youla_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, gamma2=1.2, n=12)
    check(r"Youla regulator, 12 Laguerre terms: μ2, ‖T_z1w1‖∞ \| {n}, {n} \|", youla.mu2, youla.hinf_z1w1)
    check(r"smallest achievable ‖T_z1w1‖∞ \(Youla bound\) \| ≈{n} ", smallest_gamma2(PLANT, WEIGHTS, PAPER_K1, PAPER_L))
    design = design_controller(PLANT, WEIGHTS, CASE1)
    check(r"open-loop ‖T_z1w1‖∞ \| {n} \({n} dB\)", design["analysis"]["hinf_z1w1_open_loop"],
          20 * np.log10(design["analysis"]["hinf_z1w1_open_loop"]))


def test_youla_series_and_reduced_orders_in_the_notes():
    mus = [youla_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, gamma2=1.2, n=n).mu2 for n in (5, 6, 8, 12, 16, 20)]
    check(r"n = 5: {n}, 6: {n}, 8: {n}, 12: {n},\s+16: {n}, 20: {n} ", *mus)
    three = synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=3, gamma2=1.2, seed=0)
    four = synthesize_regulator(PLANT, WEIGHTS, PAPER_K1, PAPER_L, nf=4, gamma2=1.2, seed=0)
    check(r"nf = 3: {n} in [\d.]+ s, nf = 4: {n} in", three.mu2, four.mu2)


def test_eso_row():
    lx, lw = eso_gains(PLANT)
    check(r"ESO gains for poles at −40π: Lx, Lw \| \[{n} {n}\], {n} \|", *np.ravel(lx), lw)
