"""The Python module against simulated truth and against the CLI (docs/python.md)."""
import json
import os

import numpy as np
import pytest

import strapcal


def test_result_on_the_demo_session_equals_the_cli_result_json_bit_for_bit(tmp_path, cli):
    session = tmp_path / "session"
    assert cli("simulate", "--out", session, "--quiet")[0] == 0
    rc, out, err = cli("calibrate", session, "--method", "norm-lm", "--out", tmp_path / "cli.json", "--quiet")
    assert rc == 0, err
    r = strapcal.calibrate(str(session), method="norm-lm")
    assert r.to_json() == (tmp_path / "cli.json").read_text()
    # With options by name, the same as their flags.
    rc, _, err = cli("calibrate", session, "--method", "norm-iterative", "--trim", "3", "--out", tmp_path / "it.json", "-q")
    assert rc == 0, err
    assert strapcal.calibrate(session, method="norm-iterative", trim_s=3).to_json() == (tmp_path / "it.json").read_text()


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_calibration_of_a_simulated_session_recovers_the_truth_within_the_reported_sigma(seed):
    sim = strapcal.simulate(procedure="best6", imu="paper-fog", seed=seed, dwell_s=120)
    r = strapcal.calibrate(sim, method="norm-lm")
    assert r.converged and r.status == "converged"
    for s in ("gyro", "accel"):
        est, truth = r.__getattribute__(s), sim.truth[s]
        k_err = (np.abs(est["scale_factor"]) - np.abs(truth["scale_factor"])) / est["scale_factor_sd"]
        b_err = (est["bias"] - np.array(truth["session_bias"])) / est["bias_sd"]
        # 5 sigma over 4 seeds x 12 figures: a false alarm below 3e-5.
        assert np.all(np.abs(k_err) < 5), (s, k_err)
        assert np.all(np.abs(b_err) < 5), (s, b_err)


def test_arrays_in_give_the_result_of_the_recording_they_came_from():
    sim = strapcal.simulate(seed=5, dwell_s=60)
    a = json.loads(strapcal.calibrate(sim).to_json())
    b = json.loads(strapcal.calibrate((sim.t, sim.gyro, sim.accel), session=sim.session).to_json())
    a.pop("source"), b.pop("source")
    assert a == b
    df = sim.to_pandas()
    assert list(df.columns) == ["t", "gx", "gy", "gz", "ax", "ay", "az"] and len(df) == len(sim.recording)
    c = json.loads(strapcal.calibrate(df, session=sim.session).to_json())
    c.pop("source")
    assert c == a


def test_the_trace_converges_and_apply_gives_gravity_at_rest():
    sim = strapcal.simulate(seed=2, dwell_s=60)
    r = strapcal.calibrate(sim, method="norm-iterative")
    tr = r.trace("accel")
    assert tr["lambda"].shape[1] == 3 and tr["lambda"].shape[0] == len(tr["rms_norm_error"]) >= 2
    assert np.all(np.abs(tr["lambda"][-1] - 1) < 1e-9)  # lambda -> 1 at convergence (rad/s | m/s^2 scale)
    out = r.apply(sim)
    g = sim.truth["site"]["gravity_mps2"] if "gravity_mps2" in sim.truth["site"] else None
    label, t0, t1 = sim.session.positions[0]
    sel = (out["t"] > t0 + 2) & (out["t"] < t1 - 2)
    norm = np.linalg.norm(out["accel"][sel].mean(axis=0))
    if g is not None:
        assert abs(norm - g) < 1e-4 * g
    else:
        assert abs(norm - 9.80) < 0.01
    earth_rate = 7.292115e-5  # rad/s: the gyro norm at rest
    assert abs(np.linalg.norm(out["gyro"][sel].mean(axis=0)) - earth_rate) < 0.05 * earth_rate
    # One triad's array: the same numbers.
    assert np.array_equal(r.apply(sim.accel, sensor="accel"), out["accel"])


def test_bad_input_raises_the_documented_exception_with_the_cli_message(tmp_path, cli):
    missing = tmp_path / "nowhere.csv"
    rc, _, err = cli("calibrate", missing, "--method", "norm-lm", "--out", tmp_path / "r.json")
    assert rc == 1
    with pytest.raises(strapcal.Error) as e:
        strapcal.calibrate(str(missing))
    assert not isinstance(e.value, strapcal.UsageError)
    assert err.strip() == "strapcal calibrate: " + str(e.value)
    assert e.value.exit_code == 1

    session = tmp_path / "s"
    cli("simulate", "--out", session, "--quiet", "--dwell", "60")
    rc, _, err = cli("calibrate", session, "--method", "norm", "--out", tmp_path / "r.json")
    assert rc == 2
    with pytest.raises(strapcal.UsageError) as e:
        strapcal.calibrate(session, method="norm")
    assert err.strip().endswith(str(e.value)) and "unknown method \"norm\"" in str(e.value)
    assert e.value.exit_code == 2
    with pytest.raises(strapcal.UsageError, match=r"invalid option: trim = -1 \(s\); expected >= 0"):
        strapcal.calibrate(session, trim_s=-1)
    with pytest.raises(strapcal.UsageError, match="unknown calibrate setting \"trim\""):
        strapcal.calibrate(session, trim=2)


def test_bad_arrays_raise_errors_naming_what_is_wrong():
    t = np.arange(10.0)
    g = np.zeros((10, 3))
    with pytest.raises(strapcal.UsageError, match=r"gyro: expected shape \(10, 3\)"):
        strapcal.Recording(t, np.zeros((10, 2)), g)
    bad = g.copy()
    bad[4, 1] = np.nan
    with pytest.raises(strapcal.Error, match="sample 4|line 4|index 4|sample 5"):
        strapcal.Recording(t, bad, g)
    with pytest.raises(strapcal.Error):
        strapcal.Recording(t[::-1].copy(), g, g)


def test_a_non_converged_calibration_raises_calibration_error_with_its_result():
    sim = strapcal.simulate(seed=1, dwell_s=60)
    with pytest.raises(strapcal.CalibrationError) as e:
        strapcal.calibrate(sim, method="norm-lm", max_iterations=1)
    assert isinstance(e.value, strapcal.Error) and e.value.status != "converged"
    assert e.value.result.status == e.value.status and str(e.value) == e.value.result.message
    r = strapcal.calibrate(sim, method="norm-lm", max_iterations=1, raise_on_failure=False)
    assert not r.converged


def test_allan_of_white_noise_gives_its_density_within_the_reported_bounds():
    rate, sigma = 100.0, 1e-3  # Hz, rad/s per sample
    x = np.random.default_rng(7).normal(0.0, sigma, size=200_000)
    a = strapcal.allan(x, rate_hz=rate)
    n_true = sigma / np.sqrt(rate)  # rad/s/sqrt(Hz)
    n = a["terms"]["white_noise_density"]
    assert abs(n["value"] - n_true) < 4 * n["sd"] + 1e-3 * n_true
    expected = n_true / np.sqrt(a["tau_s"])
    inside = (a["adev_low"] <= expected) & (expected <= a["adev_high"])
    assert inside.mean() > 0.5  # 1-sigma bounds: about 68 % hold the truth
    two = strapcal.allan(np.stack([x, x], axis=1), rate_hz=rate, names=["gx", "gy"])
    assert [c["name"] for c in two] == ["gx", "gy"] and np.array_equal(two[0]["adev"], a["adev"])


def test_compare_against_truth_and_read_of_a_session_recording(tmp_path, cli):
    sim = strapcal.simulate(seed=3, dwell_s=60)
    r1 = strapcal.calibrate(sim, method="norm-lm")
    r2 = strapcal.calibrate(sim, method="norm-iterative")
    c = strapcal.compare([r1, r2], labels=["lm", "iterative"], truth=sim)
    df = c.to_pandas()
    assert len(df) > 0 and "lm" in c.table() and json.loads(c.to_json())
    session = tmp_path / "s"
    cli("simulate", "--out", session, "--quiet", "--dwell", "60", "--seed", "3")
    rec = strapcal.read(session / "imu.csv")
    assert len(rec) == len(sim.recording) and rec.skipped == 0
    assert np.allclose(rec.gyro, sim.gyro, rtol=0, atol=5e-5)  # imu.csv holds 4 decimals (counts)


def test_calibrate_many_runs_a_batch_and_its_units_recover_their_truth(tmp_path):
    manifest = {"format": "strapcal-batch", "version": 1,
                "defaults": {"simulate": {"procedure": "best6", "imu": "paper-fog", "dwell_s": 60}},
                "limits": {"max_gyro_bias_degph": 5.0},
                "simulate_units": {"count": 4, "first_seed": 21},
                "units": [{"serial": "BAD", "input": str(tmp_path / "missing.csv")}]}
    calls = []
    s = strapcal.calibrate_many(manifest, out=tmp_path / "out", jobs=2, progress=lambda *a: calls.append(a))
    assert (s["passed"], s["errors"]) == (4, 1)
    assert calls[-1][0] == calls[-1][1] == 5
    df = s.to_pandas()
    sims = df[df.serial.str.startswith("SIM-")]
    assert len(sims) == 4
    for col in ("gyro_sf_error_sigma_x", "gyro_bias_error_sigma_z", "accel_sf_error_sigma_y"):
        assert (sims[col].abs() < 5).all(), col
    assert "cannot open" in df[df.serial == "BAD"].message.iloc[0]
    assert json.loads(s.results[1])["format"] == "strapcal-calibration"
    again = strapcal.calibrate_many(manifest, out=tmp_path / "out")
    assert again["skipped_done"] == 5 and again["calibrated"] == 0


def test_apply_subtracts_the_gyro_g_sensitivity_with_the_specific_force_of_the_same_sample():
    # A consumer IMU on many poses: the gyro g-sensitivity G is chosen, and apply gives the library's
    # ApplyCalibration: (I + E)^-1 ((y - B) / K) - G f, f the calibrated specific force of that sample.
    sim = strapcal.simulate(procedure="multi-pose", imu="consumer", seed=2)
    site = sim.truth["site"]
    r = strapcal.calibrate((sim.t, sim.gyro, sim.accel), latitude_deg=site["latitude_deg"],
                           height_m=site["height_m"], init_s=8)  # its first rest is 10 s
    g = r.gyro
    assert g["g_sensitivity"] is not None, g
    G = np.asarray(g["g_sensitivity"])
    out = r.apply(sim)
    E = np.asarray(g["misalignment"]) if g["misalignment"] is not None else np.zeros((3, 3))
    x = (sim.gyro - np.asarray(g["bias"])) / np.asarray(g["scale_factor"])
    expect = np.linalg.solve(np.eye(3) + E, x.T).T - out["accel"] @ G.T
    assert np.allclose(out["gyro"], expect, rtol=0, atol=1e-12)
    # One triad's array: the same numbers with accel=, refused without it (G needs the specific force).
    assert np.array_equal(r.apply(sim.gyro, sensor="gyro", accel=sim.accel), out["gyro"])
    with pytest.raises(strapcal.UsageError) as e:
        r.apply(sim.gyro, sensor="gyro")
    assert "accel=" in str(e.value)
    # At the first rest the calibrated rate is the Earth rate: G f (about 3e-3 rad/s) is gone.
    label, t0, t1 = sim.session.positions[0]
    sel = (out["t"] > t0 + 2) & (out["t"] < t1 - 2)
    gf = np.linalg.norm(out["accel"][sel].mean(axis=0) @ G.T)
    earth_rate = site["earth_rate_radps"]
    assert gf > 20 * earth_rate
    assert abs(np.linalg.norm(out["gyro"][sel].mean(axis=0)) - earth_rate) < 0.1 * gf


def test_calibrate_thermal_equals_the_cli_file_and_apply_needs_each_samples_temperature(tmp_path, cli):
    dirs = []
    for k, temp in enumerate((0, 20, 40)):
        d = tmp_path / f"s{k}"
        rc, _, err = cli("simulate", "--procedure", "best6", "--imu", "nav-fog", "--unit-seed", "4", "--seed", 40 + k,
                         "--dwell", "20", "--rate", "20", "--temperature-profile", "soak", "--temperature-c", temp,
                         "-q", "--out", d)
        assert rc == 0, err
        dirs.append(str(d))
    rc, _, err = cli("calibrate", *dirs, "--method", "norm-lm", "--thermal", "--thermal-bias-order", "1",
                     "--thermal-scale-factor-order", "1", "-q", "--out", tmp_path / "t.json")
    assert rc == 0, err
    r = strapcal.calibrate_thermal(dirs, thermal={"bias_order": 1, "scale_factor_order": 1})
    assert r.to_json() == (tmp_path / "t.json").read_text()
    assert r.thermal["valid_range_c"][1] == pytest.approx(40, abs=0.01)
    assert strapcal.Result.load(tmp_path / "t.json").thermal is not None
    table = np.genfromtxt(os.path.join(dirs[1], "imu.csv"), delimiter=",", names=True)
    gyro = np.column_stack([table["gx"], table["gy"], table["gz"]])
    accel = np.column_stack([table["ax"], table["ay"], table["az"]])
    with pytest.raises(strapcal.UsageError, match="give each sample's temperature temp_c"):
        r.apply(accel, sensor="accel")
    # At the reference temperature the thermal terms change nothing: the plain calibration's output.
    t0 = r.thermal["reference_c"]
    at_t0 = r.apply(accel, sensor="accel", temp_c=np.full(len(accel), t0))
    no_thermal = json.loads(r.to_json())
    del no_thermal["thermal"]
    plain = strapcal.Result.from_json(json.dumps(no_thermal))
    assert np.allclose(at_t0, plain.apply(accel, sensor="accel"), rtol=0, atol=1e-12)
    # At each sample's temperature: the outputs brought to T0, y' = (y - B(T)) k0 / K(T) + b0 (docs/thermal.md).
    temp = table["temp_c"]
    corrected = accel.copy()
    for i, axis in enumerate(r.thermal["accel"]):
        b, k = axis["bias"]["coefficients"], axis["scale_factor"]["coefficients"]
        d = temp - t0
        corrected[:, i] = (accel[:, i] - (b[0] + b[1] * d)) * k[0] / (k[0] + k[1] * d) + b[0]
    assert np.allclose(r.apply(accel, sensor="accel", temp_c=temp), plain.apply(corrected, sensor="accel"),
                       rtol=1e-12, atol=1e-12)
    # Outside the range by more than the margin: an error, nothing returned.
    with pytest.raises(strapcal.Error, match="outside the calibrated range"):
        r.apply(accel, sensor="accel", temp_c=np.full(len(accel), 80.0))
    with pytest.raises(strapcal.Error, match="expected a finite temperature"):
        r.apply(gyro, sensor="gyro", accel=accel, temp_c=np.full(len(accel), np.nan))
    both = r.apply(gyro, sensor="gyro", accel=accel, temp_c=table["temp_c"])
    assert both.shape == gyro.shape
