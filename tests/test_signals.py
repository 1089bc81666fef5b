"""Injected signals against their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from armcosim.errors import ArmcosimError
from armcosim.scenario.signals import parse_terms, state_terms, table

H = 1e-3
T = np.arange(20000) * H


def values(spec, tmp_path=None, seed=0):
    return table(parse_terms(spec, "test", tmp_path), T, np.random.default_rng(seed), H)


def test_sine_and_its_slope():
    v, r = values({"kind": "sine", "amplitude": 10.0, "frequency": 0.5})
    assert np.allclose(v, 10 * np.sin(np.pi * T)) and np.allclose(r, 10 * np.pi * np.cos(np.pi * T))


def test_pulse_train_has_the_stated_period_width_and_amplitude():
    v, _ = values([{"kind": "step", "amplitude": -50.0}, {"kind": "pulse", "amplitude": 100.0, "period": 0.6,
                                                            "width": 0.3}])
    assert set(np.round(np.unique(v), 9)) == {-50.0, 50.0}
    assert np.mean(v == 50.0) == pytest.approx(0.5, abs=0.01)
    assert v[int(0.61 / H)] == 50.0 and v[int(0.31 / H)] == -50.0


def test_white_noise_has_variance_psd_over_step():
    v, _ = values({"kind": "white", "psd": 1.0})
    assert np.var(v) == pytest.approx(1.0 / H, rel=0.03)  # 20 000 samples: ±3 % is > 4 sigma


def test_chirp_instantaneous_frequency_sweeps_linearly():
    v, r = values({"kind": "chirp", "amplitude": 1.0, "f0": 0.5, "f1": 5.0, "duration": 20.0})
    zero_crossings = np.nonzero(np.diff(np.sign(v)) != 0)[0]
    assert len(zero_crossings) == pytest.approx(2 * (0.5 + 5.0) / 2 * 20.0, rel=0.02)
    assert np.max(np.abs(r)) == pytest.approx(2 * math.pi * 5.0, rel=0.01)


def test_csv_signal_is_interpolated_with_its_slope(tmp_path):
    (tmp_path / "tau.csv").write_text("# time, torque\n0, 0\n1, 2\n2, 2\n")
    v, r = values({"kind": "csv", "file": "tau.csv"}, tmp_path)
    assert v[500] == pytest.approx(1.0) and r[500] == pytest.approx(2.0) and r[1500] == pytest.approx(0.0)
    assert v[-1] == pytest.approx(2.0)


def test_multisine_holds_every_line_at_its_amplitude():
    f = [0.2, 1.0, 3.0]
    v, _ = values({"kind": "multisine", "amplitude": 3.0, "frequencies": f})
    spectrum = np.abs(np.fft.rfft(v)) * 2 / len(v)
    freqs = np.fft.rfftfreq(len(v), H)
    for fi in f:
        assert spectrum[np.argmin(np.abs(freqs - fi))] == pytest.approx(3.0 / math.sqrt(3), rel=1e-6)


def test_start_and_stop_window_a_term():
    v, _ = values({"kind": "constant", "value": 2.0, "start": 5.0, "stop": 6.0})
    assert v[4999] == 0.0 and v[5000] == 2.0 and v[5999] == 2.0 and v[6000] == 0.0


def test_state_terms_read_an_output():
    (term,) = state_terms(parse_terms({"kind": "sin_of", "of": "plant.theta", "amplitude": 30.0}, "t"))
    assert term.value(math.pi / 2, 1.0) == pytest.approx(30.0) and term.source == "plant.theta"


@pytest.mark.parametrize("spec,match", [({"kind": "saw"}, "kind: = 'saw'; allowed"),
                                        ({"kind": "sine", "amplitude": 1.0}, "frequency: missing"),
                                        ({"kind": "pulse", "amplitude": 1, "period": 0.1, "width": 0.2}, "width"),
                                        ({"kind": "white", "psd": -1.0}, "psd"),
                                        ({"kind": "sine", "amplitude": float("nan"), "frequency": 1.0}, "finite")])
def test_bad_terms_are_refused_with_the_key(spec, match):
    with pytest.raises(ArmcosimError, match=match):
        parse_terms(spec, "inputs[0].signal")


def test_a_run_draws_its_realisation_block_by_block_as_a_whole_run_draw_gives_it():
    """The seeded noise and tabulated signals of fig10 (connection noise, white process noise, the
    pulses and steps switched on at 20 s), drawn in blocks of odd sizes, are those of one whole-run
    draw bit for bit; and the shared generator is left where the operators' tremor always began."""
    from armcosim import scenario
    from armcosim.cosim.manipulators import Realisation

    sc = scenario.load("fig10")
    whole_rng = np.random.default_rng(sc.seed)
    whole = Realisation(sc, whole_rng).block(0, sc.steps)
    blocks_rng = np.random.default_rng(sc.seed)
    streamed = Realisation(sc, blocks_rng)
    pieces, k = [], 0
    for size in (1, 999, 17_000, 3, 40_000):
        size = min(size, sc.steps - k)
        if size:
            pieces.append(streamed.block(k, size))
            k += size
    assert k == sc.steps
    for index in whole.noise:
        assert np.array_equal(np.concatenate([b.noise[index] for b in pieces]), whole.noise[index])
    for name in whole.values:
        assert np.array_equal(np.concatenate([b.values[name] for b in pieces]), whole.values[name]), name
        assert np.array_equal(np.concatenate([b.rates[name] for b in pieces]), whole.rates[name]), name
        assert np.array_equal(np.concatenate([b.on[name] for b in pieces]), whole.on[name]), name
    # the whole draw as the master made it before: one generator, the arrays one after the other
    rng = np.random.default_rng(sc.seed)
    noise = rng.standard_normal(sc.steps) * np.sqrt(1e-12 / sc.step)
    white = rng.standard_normal(sc.steps) * np.sqrt(1.44e-6 / sc.step)
    assert np.array_equal(whole.noise[0], noise) and np.array_equal(whole.values["process_noise"], white)
    assert rng.standard_normal() == whole_rng.standard_normal() == blocks_rng.standard_normal()
