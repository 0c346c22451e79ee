"""fit_rest_noise: the rests' noise model (docs/python.md) against a simulated recording's truth."""
import math

import numpy as np
import pytest

import strapcal

TERMS = ("white_noise_density", "bias_instability", "random_walk")


def sigma_bound(checks, family_alpha=1e-3):
    """Two-sided n-sigma bound for `checks` checks (Bonferroni), as tests/test_util.hpp's SigmaBound."""
    p, lo, hi = family_alpha / max(checks, 1), 0.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if math.erfc(mid / math.sqrt(2)) > p else (lo, mid)
    return hi


def truth_in_counts(sim, sensor):
    """The simulated unit's noise figures per axis in counts: input units times |scale factor|."""
    t = sim.truth[sensor]
    k = np.abs(np.asarray(t["scale_factor"]))
    return {term: np.asarray(t[term]) * k for term in TERMS}


def test_fitted_terms_are_within_their_sigma_of_the_truth_and_the_others_are_the_priors():
    checks, seen = [], 0
    for seed in (11, 12, 13):
        sim = strapcal.simulate(procedure="best6", imu="nav-fog", seed=seed, dwell_s=300, rate_hz=10,
                                latitude_deg=-41.3, height_m=30)
        prior = {s: sim.truth[s] for s in ("gyro", "accel")}  # the unit's own figures
        fit = strapcal.fit_rest_noise(sim, prior=prior)
        assert len(fit["rests"]) == 6 and fit["sample_rate_hz"] == pytest.approx(10, rel=1e-6)
        assert fit["report"] and fit["full_report"]
        for sensor in ("gyro", "accel"):
            m, truth = fit[sensor], truth_in_counts(sim, sensor)
            assert m["rests"] == 6 and m["shortest_rest_s"] > 290 and m["noise_source"]
            # White noise: determined on every axis of the FOG and quartz channels.
            assert all(m["determined"]["white_noise_density"]), (seed, sensor, m["source"])
            for term in TERMS:
                for i in range(3):
                    assert m["determined"][term][i] == (m["source"][term][i] == "rests")
                    if m["determined"][term][i]:
                        sd = m["fitted_sd"][term][i]
                        assert sd > 0 and math.isfinite(sd)
                        assert m[term][i] == m["fitted"][term][i]
                        checks.append(((m[term][i] - truth[term][i]) / sd, (seed, sensor, term, i)))
                        seen += term != "white_noise_density"
                    elif m["source"][term][i] == "prior":
                        assert m[term][i] == pytest.approx(truth[term][i], rel=1e-9, abs=1e-300), (seed, sensor, term)
    bound = sigma_bound(len(checks))
    for z, what in checks:
        assert abs(z) < bound, (what, z, bound)
    assert len(checks) >= 18  # white noise on 6 channels, 3 seeds; bias instability where the rests see it


def test_without_a_prior_terms_the_rests_do_not_determine_are_not_the_priors_and_bad_words_raise():
    sim = strapcal.simulate(procedure="best6", imu="nav-fog", seed=14, dwell_s=60, rate_hz=10)
    fit = strapcal.fit_rest_noise(sim, use="rests")
    for sensor in ("gyro", "accel"):
        assert "prior" not in fit[sensor]["source"]["bias_instability"]
        assert all(fit[sensor]["determined"]["white_noise_density"])
    with pytest.raises(strapcal.UsageError, match="independent|correlated"):
        strapcal.fit_rest_noise(sim, use="datasheet")
    with pytest.raises(strapcal.UsageError):
        strapcal.fit_rest_noise(sim, min_value_to_sd=-1)


def test_rests_detected_in_a_recording_without_a_session_give_its_white_noise_within_its_sigma():
    sim = strapcal.simulate(procedure="paper24", imu="nav-fog", seed=15, dwell_s=30, rate_hz=10)
    fit = strapcal.fit_rest_noise(sim.recording, gravity_mps2=sim.truth["site"]["gravity_mps2"], init_s=20)
    assert len(fit["rests"]) == 24
    bound = sigma_bound(6)
    for sensor in ("gyro", "accel"):
        m, truth = fit[sensor], truth_in_counts(sim, sensor)
        assert "prior" not in sum(m["source"].values(), [])  # no session, no prior: nothing from a prior
        for i in range(3):
            assert m["determined"]["white_noise_density"][i], (sensor, m["source"])
            z = (m["white_noise_density"][i] - truth["white_noise_density"][i]) / m["fitted_sd"]["white_noise_density"][i]
            assert abs(z) < bound, (sensor, i, z)
