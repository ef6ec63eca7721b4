"""The fitted vehicle sets against the firmware recordings they were fitted to
(docs/vehicle/, made by ``scp-sim calibrate``), and the fit itself on a known vehicle."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.physics import vehicles
from sim_bridge.sitl import fit, steps

DOCS = Path(__file__).resolve().parents[3] / "docs" / "vehicle"
FIRMWARE = [("px4", "px4"), ("arducopter", "ardupilot")]


@pytest.mark.parametrize("kind, personality", FIRMWARE)
def test_fitted_set_follows_the_recorded_firmware_within_the_band(kind, personality):
    record = steps.StepRecord.from_csv(DOCS / f"{kind}_steps.csv")
    model = fit.simulate(vehicles.BY_NAME[personality], record)
    assert fit.band_violations(record, model, fit.BANDS[personality]) == []


@pytest.mark.parametrize("kind, personality", FIRMWARE)
def test_the_ideal_vehicle_of_earlier_versions_is_outside_the_band(kind, personality):
    record = steps.StepRecord.from_csv(DOCS / f"{kind}_steps.csv")
    model = fit.simulate(vehicles.IDEAL, record)
    assert fit.band_violations(record, model, fit.BANDS[personality])


@pytest.mark.parametrize("kind, personality", FIRMWARE)
def test_presets_are_the_documented_fit(kind, personality):
    info = json.loads((DOCS / f"{kind}_fit.json").read_text())
    fitted = {**info["fitted"], **info["drift"]}
    preset = vehicles.BY_NAME[personality]
    assert {k: getattr(preset, k) for k in fitted} == fitted


def test_drift_fit_recovers_the_drift_of_a_simulated_vehicle():
    record = steps.StepRecord.from_csv(DOCS / "px4_steps.csv")
    simulated = fit.simulate(vehicles.PX4_SIH, record)
    sigma, _ = fit.fit_drift(simulated)
    assert sigma == pytest.approx(vehicles.PX4_SIH.drift_m_s, rel=0.5)
    quiet = fit.simulate(dataclasses.replace(vehicles.PX4_SIH, drift_m_s=0.0), record)
    assert fit.fit_drift(quiet)[0] < 0.02


def test_fit_recovers_a_known_vehicle():
    truth = vehicles.PX4_SIH
    program = steps.default_program()[:4]  # hover, step, reversal, stop
    t = np.arange(1, round(sum(s.duration_s for s in program) / 0.02)) * 0.02  # 50 Hz
    zeros = np.zeros((len(t), 3))
    record = fit.simulate(truth, steps.StepRecord("synthetic", t, zeros, zeros, zeros, program))
    start = dataclasses.replace(truth, vel_p_1_s=2.2, vel_i_1_s2=0.2, drag_1_s=0.5)
    fitted, err = fit.fit(record, start, {k: fit.FIELDS_UNSHAPED[k]
                                          for k in ("vel_p_1_s", "vel_i_1_s2", "drag_1_s")})
    assert err < 1e-3
    for k in ("vel_p_1_s", "vel_i_1_s2", "drag_1_s"):
        assert getattr(fitted, k) == pytest.approx(getattr(truth, k), rel=0.02), k
