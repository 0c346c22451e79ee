"""numpy input is used without a copy when C-contiguous float64, with one copy otherwise:
checked by the peak memory (VmHWM, reset through /proc/self/clear_refs) on a 10 M-sample recording."""
import os

import numpy as np
import pytest

import strapcal

N_TARGET = 10_000_000


def _status_kib(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise KeyError(key)


def _reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM to the current RSS (Linux >= 4.0)
    except OSError:
        pytest.skip("cannot reset the peak RSS (/proc/self/clear_refs)")


def _peak_increase_mib(fn):
    """Runs fn() and returns (its result, peak RSS over the RSS before it (MiB))."""
    _reset_peak()
    before = _status_kib("VmRSS")
    out = fn()
    return out, (_status_kib("VmHWM") - before) / 1024.0


def test_a_ten_million_sample_recording_is_calibrated_without_a_copy_of_its_arrays():
    # best6 with 8350 s dwells at 200 Hz: 10 M samples (t, gyro, accel: 560 MB of float64).
    sim = strapcal.simulate(procedure="best6", imu="paper-fog", seed=1, dwell_s=8350)
    n = len(sim.recording)
    assert n >= N_TARGET
    t, g, a = np.array(sim.t), np.array(sim.gyro), np.array(sim.accel)  # the caller's own arrays
    del sim.recording
    size_mib = (t.nbytes + g.nbytes + a.nbytes) / 2**20
    triad_mib = g.nbytes / 2**20

    rec, grow = _peak_increase_mib(lambda: strapcal.Recording(t, g, a))
    assert rec.is_view and np.shares_memory(rec.gyro, g) and np.shares_memory(rec.t, t)
    assert grow < 0.01 * size_mib, f"building a Recording of {size_mib:.0f} MiB took {grow:.0f} MiB"

    res, grow_cal = _peak_increase_mib(lambda: strapcal.calibrate((t, g, a), session=sim.session))
    assert res.converged
    # The estimators' own working memory (one window of one axis at a time) is far below one copy.
    assert grow_cal < 0.25 * size_mib, f"calibrating {size_mib:.0f} MiB of arrays took {grow_cal:.0f} MiB more"

    g_fortran = np.asfortranarray(g)  # not C-contiguous: one copy of this triad, no more
    _, grow_f = _peak_increase_mib(lambda: strapcal.calibrate((t, g_fortran, a), session=sim.session))
    assert grow_f < triad_mib + 0.25 * size_mib
    assert grow_f > 0.8 * triad_mib  # the copy is there (the check above measures what it says)
    g32 = g.astype(np.float32)
    _, grow_32 = _peak_increase_mib(lambda: strapcal.Recording(t, g32, a))
    assert 0.8 * triad_mib < grow_32 < 1.2 * triad_mib
    print(f"\nzero-copy: {n} samples, arrays {size_mib:.0f} MiB; peak RSS increase: Recording {grow:.1f} MiB, "
          f"calibrate {grow_cal:.1f} MiB; Fortran-order gyro calibrate {grow_f:.1f} MiB, float32 gyro "
          f"Recording {grow_32:.1f} MiB (one triad: {triad_mib:.0f} MiB)")
