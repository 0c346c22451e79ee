"""strapcal: calibration of strapdown IMUs (FOG + quartz accelerometers, MEMS) from Python.

The same library as the ``strapcal`` command, with the same option names (the
CLI's flags as keyword arguments: ``--trim`` is ``trim_s``, ``--gravity`` is
``gravity_mps2``) and the same messages. Units: SI inside (t in s, rad/s,
m/s^2); raw outputs in the recording's unit (counts unless a reader option
says otherwise); engineering units (deg/h, ug, ppm) only in names that say so.

    import strapcal
    sim = strapcal.simulate(procedure="best6", imu="paper-fog", seed=1)
    res = strapcal.calibrate(sim.recording, session=sim.session, method="norm-lm")
    print(res.report())
    adev = strapcal.allan(sim.recording.gyro[:, 2], rate_hz=200)

Errors raise strapcal.Error (bad data, the CLI's exit code 1) or its subclass
strapcal.UsageError (bad options, exit code 2), and strapcal.CalibrationError
(an Error) when a calibration does not converge. docs/python.md has the rest.
"""
from __future__ import annotations

import json as _json
import os as _os
from typing import Any, Callable, Iterable, Optional, Sequence, Union

import numpy as _np

from . import _strapcal
from ._strapcal import Error, Recording, Session, UsageError

__all__ = [
    "Error", "UsageError", "CalibrationError", "Recording", "Session", "Simulation", "Result", "Detection",
    "Comparison", "BatchSummary", "simulate", "read", "detect", "calibrate", "allan", "compare", "calibrate_many",
    "calibrate_thermal", "fit_rest_noise",
]
__version__ = "0.1.0"

PathLike = Union[str, "_os.PathLike[str]"]


class CalibrationError(Error):
    """A calibration that did not converge (or was refused); ``.result`` holds what it gave, ``.status`` its status.

    The message is the one ``strapcal calibrate`` prints for the same input.
    """

    def __init__(self, message: str, result: "Result"):
        super().__init__(message)
        self.result = result
        self.status = result.status
        self.exit_code = 1
        self.file, self.line, self.column = "", 0, 0


def _is_path(x: Any) -> bool:
    return isinstance(x, (str, _os.PathLike))


class Simulation:
    """A simulated session with known truth.

    ``recording``: the samples (t in s; gyro and accel outputs in counts, (n, 3)),
    ``session``: where the positions are, ``truth``: the true parameters (dict,
    truth.json of ``strapcal simulate``: scale factors in counts per rad/s and
    counts per m/s^2, biases in counts).
    """

    def __init__(self, native: Any):
        self._native = native
        self.recording: Recording = native.recording
        self.session: Session = native.session
        self.truth_json: str = native.truth_json
        self.truth: dict = _json.loads(native.truth_json)

    @property
    def t(self) -> _np.ndarray:
        """Times (s), (n,), a read-only view."""
        return self.recording.t

    @property
    def gyro(self) -> _np.ndarray:
        """Gyro outputs (counts), (n, 3), a read-only view."""
        return self.recording.gyro

    @property
    def accel(self) -> _np.ndarray:
        """Accelerometer outputs (counts), (n, 3), a read-only view."""
        return self.recording.accel

    def to_pandas(self):
        """The samples as a pandas DataFrame: t (s), gx gy gz, ax ay az (counts)."""
        return recording_to_pandas(self.recording)

    def __repr__(self) -> str:
        return f"<strapcal.Simulation: {len(self.recording)} samples, {len(self.session.positions)} positions>"


def recording_to_pandas(rec: Recording):
    """A Recording as a pandas DataFrame: t (s), gx gy gz, ax ay az (the recording's unit)."""
    import pandas as pd

    g, a = rec.gyro, rec.accel
    return pd.DataFrame({"t": rec.t, "gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                         "ax": a[:, 0], "ay": a[:, 1], "az": a[:, 2]})


class Result:
    """A calibration's result.

    ``gyro`` and ``accel``: dicts (or None) with scale_factor (counts per rad/s |
    counts per m/s^2, signed) and bias (counts), their 1-sigma ``*_sd``,
    misalignment (rad, 3x3, or None), chi2, dof, chi2_p_value, iterations,
    status. ``status``: "converged", "no-convergence", "refused-weak-design",
    "failed-check", "failed".
    """

    def __init__(self, native: Any, thermal_json: Optional[str] = None, name: str = "result.json"):
        self._native = native
        self._thermal_json = thermal_json  # the file's text when it has thermal terms
        self._name = name

    @classmethod
    def load(cls, path: PathLike) -> "Result":
        """Reads a result file (``strapcal calibrate --out``)."""
        native = _strapcal.Result.load(path)
        with open(path, encoding="utf-8") as f:
            text = f.read()
        return cls(native, text if '"thermal"' in text else None, str(path))

    @classmethod
    def from_json(cls, text: str, name: str = "result.json") -> "Result":
        return cls(_strapcal.Result.from_json(text, name), text if '"thermal"' in text else None, name)

    @property
    def thermal(self) -> Optional[dict]:
        """The thermal terms (the file's "thermal" object: reference_c, valid_range_c, per triad and axis
        bias and scale_factor polynomials in T - T0 with their sd), or None without them."""
        return _json.loads(self._thermal_json)["thermal"] if self._thermal_json else None

    status = property(lambda self: self._native.status)
    converged = property(lambda self: self._native.converged)
    message = property(lambda self: self._native.message)
    method = property(lambda self: self._native.method)
    source = property(lambda self: self._native.source)
    warnings = property(lambda self: self._native.warnings)
    positions = property(lambda self: self._native.positions)
    gyro = property(lambda self: self._native.gyro)
    accel = property(lambda self: self._native.accel)

    def report(self, full: bool = True) -> str:
        """The report ``strapcal calibrate`` prints: the brief lines, and the full report unless full=False."""
        brief = self._native.brief_report()
        return brief + "\n" + self._native.full_report() if full else brief

    def to_json(self) -> str:
        """The result file's text, byte for byte what ``strapcal calibrate --out`` writes."""
        return self._thermal_json if self._thermal_json else self._native.to_json()

    def save(self, path: PathLike) -> None:
        """Writes the result file (strapcal-calibration JSON)."""
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.to_json())

    def trace(self, sensor: str = "gyro") -> Optional[dict]:
        """The estimator's iterations of one triad ("gyro" or "accel"), for convergence plots:
        lambda (k, 3) scale-factor coefficient (1, -> 1), mu (k, 3) bias step (counts, -> 0),
        rms_norm_error (k,) rms of |u| - R over the positions (rad/s | m/s^2). None without that triad."""
        return self._native.trace(sensor)

    def apply(self, samples: Any, sensor: Optional[str] = None, accel: Any = None, *, temp_c: Any = None,
              t: Any = None, allow_extrapolation_c: Optional[float] = None):
        """Calibrated inputs of raw outputs, as ``strapcal apply`` writes them.

        With thermal terms (a ``calibrate_thermal`` result), ``temp_c`` (n,) gives each sample's
        temperature (deg C) and is required; ``t`` (s) each sample's time (a Recording's own by
        default; needed with a dT/dt term). A temperature outside the calibrated range by more
        than the file's margin (or ``allow_extrapolation_c``, deg C) raises Error before anything
        is computed.

        ``samples``: a Recording or Simulation -> dict t (s), gyro (rad/s), accel (m/s^2)
        for the triads the result holds; or an (n, 3) array of one triad's outputs
        (counts) with ``sensor`` "gyro" or "accel" -> (n, 3) in rad/s or m/s^2.
        A gyro calibration with a g-sensitivity G gives the rate less G f, f the calibrated
        specific force of the same sample: with an array, give the accelerometer outputs
        of the same samples as ``accel``.
        """
        if isinstance(samples, Simulation):
            samples = samples.recording
        if self._thermal_json is not None:
            if temp_c is None:
                raise UsageError("apply: the calibration has thermal terms: give each sample's temperature temp_c (deg C)")
            if isinstance(samples, Recording):
                g, a = _strapcal.thermal_correct(self._thermal_json, self._name, samples.t if t is None else t,
                                                 temp_c, samples.gyro, samples.accel, allow_extrapolation_c)
                w, f = self._native.apply_triads(g, a)
                out = {"t": samples.t}
                for s_, v in (("gyro", w), ("accel", f)):
                    if getattr(self, s_) is not None and getattr(self, s_)["status"] == "converged":
                        out[s_] = v
                return out
            if sensor not in ("gyro", "accel"):
                raise UsageError("apply: give sensor=\"gyro\" or \"accel\" with an array of outputs")
            g, a = _strapcal.thermal_correct(self._thermal_json, self._name, t, temp_c,
                                             samples if sensor == "gyro" else None,
                                             samples if sensor == "accel" else accel, allow_extrapolation_c)
            if sensor == "gyro" and accel is not None:
                return self._native.apply_triads(g, a)[0]
            return self._native.apply_triad(sensor, g if sensor == "gyro" else a)
        if temp_c is not None:
            raise UsageError("apply: temp_c given, but the calibration has no thermal terms")
        if isinstance(samples, Recording):
            has = {s: getattr(self, s) is not None and getattr(self, s)["status"] == "converged"
                   for s in ("gyro", "accel")}
            w, f = self._native.apply_triads(samples.gyro if has["gyro"] else None, samples.accel)
            out = {"t": samples.t}
            if has["gyro"]:
                out["gyro"] = w
            if has["accel"]:
                out["accel"] = f
            return out
        if sensor is None:
            raise UsageError("apply: give sensor=\"gyro\" or \"accel\" with an array of outputs")
        if sensor == "gyro" and accel is not None:
            if self.gyro is None or self.gyro["status"] != "converged":
                return self._native.apply_triad(sensor, samples)  # the library's message
            return self._native.apply_triads(samples, accel)[0]
        return self._native.apply_triad(sensor, samples)

    def __repr__(self) -> str:
        return f"<strapcal.Result {self.method} {self.status}>"


def simulate(procedure: str = "best6", imu: str = "paper-fog", seed: int = 1, **settings: Any) -> Simulation:
    """Simulates a session with known truth (``strapcal simulate``), into memory.

    procedure, imu: preset names or JSON files; seed: the truth and noise draw.
    settings: the other flags of ``strapcal simulate`` by name: latitude_deg (deg), height_m (m),
    gravity_mps2 (m/s^2), dwell_s (s), rate_hz (Hz), placement_error_deg (deg), turn_rate_deg_s
    (deg/s), turns (1), output ("rates", "increments"), temperature (bool), slew_rate_deg_s (deg/s),
    min_slew_s (s), spin_up_s (s). Samples are the simulated outputs (counts) before imu.csv's rounding.
    """
    return Simulation(_strapcal.simulate(procedure=procedure, imu=imu, seed=seed, **settings))


def read(path: Union[PathLike, Sequence[PathLike]], **reader_options: Any) -> Recording:
    """Reads a recording (one table, or the imu_tk pair [accel file, gyro file]) like every CLI command.

    reader_options: the reader flags by name (docs/reader.md): format, delimiter, header, columns
    ("t=time,gx=4" or a dict), time_unit ("s", "ms", "us", "ns", "samples"), rate_hz (Hz), gyro_unit,
    accel_unit, gyro_scale, accel_scale (1), comment_chars, skip_bad_lines (bool). The Recording's
    ``skipped`` and ``read_summary`` attributes say what skip_bad_lines dropped.
    """
    rec, skipped, summary = _strapcal.read(path, **reader_options)
    rec.skipped, rec.read_summary = skipped, summary
    return rec


class Detection(dict):
    """Static intervals found in a recording (``strapcal detect``): intervals [(start (s), end (s),
    first sample, end sample)], multiplier (1), threshold (unit^2), report (str), json (the
    ``detect --out`` text) and session (a Session template of the rests and motions)."""

    def __repr__(self) -> str:
        return f"<strapcal.Detection: {self['report']}>"


def detect(recording: Union[Recording, Simulation], **detector_options: Any) -> Detection:
    """Finds the static intervals of a recording (docs/detect.md).

    detector_options by name: init_s (s), window_samples, multipliers (list), min_duration_s (s),
    edge_trim_s (s), min_intervals, gravity_mps2 (m/s^2: the norm fit's reference).
    """
    if isinstance(recording, Simulation):
        recording = recording.recording
    return Detection(_strapcal.detect(recording, **detector_options))


def _as_recording(x: Any) -> Recording:
    if isinstance(x, Simulation):
        return x.recording
    if isinstance(x, Recording):
        return x
    if isinstance(x, dict):
        return Recording(x["t"], x["gyro"], x["accel"])
    if hasattr(x, "columns") and hasattr(x, "to_numpy"):  # a pandas DataFrame like to_pandas() gives
        return Recording(x["t"].to_numpy(), x[["gx", "gy", "gz"]].to_numpy(), x[["ax", "ay", "az"]].to_numpy())
    if isinstance(x, (tuple, list)) and len(x) == 3 and not all(_is_path(p) for p in x):
        return Recording(*x)
    raise UsageError("calibrate: expected a Recording, a Simulation, (t, gyro, accel) arrays, a DataFrame, "
                     f"or a path; got {type(x).__name__}")


def calibrate(data: Any, session: Union[None, Session, PathLike] = None, prior: Union[None, PathLike, dict] = None,
              *, method: str = "norm-lm", raise_on_failure: bool = True, **settings: Any) -> Result:
    """Calibrates (``strapcal calibrate``), returning a Result.

    data: a Recording or Simulation; (t, gyro, accel) arrays (t in s, outputs (n, 3) in counts or SI:
    C-contiguous float64 arrays are used without a copy); a session directory or session.json; or
    recording file(s) (then reader options by name are accepted too).
    session: a Session or a session file (its windows); None: the data's own session (a session
    directory), or the rests are detected.
    prior: factory values (a file or dict like truth.json); None: the session's nominal values.
    method: "norm-iterative", "norm-lm", "tilt-aided", "rate", "known-attitude", ... (--method).
    settings: the calibrate flags by name: sensor, model, gyro_method, gyro_bias, trim_s (s),
    max_iterations, accept_weak_design, gravity_mps2 (m/s^2), latitude_deg (deg), height_m (m),
    accel_calibration (a result file), and the detector's (see detect()).
    A calibration that does not converge raises CalibrationError with the CLI's message (its
    ``.result`` holds the estimate) unless raise_on_failure=False.
    """
    settings["method"] = method
    if isinstance(data, Simulation) and session is None:
        session = data.session
    paths = _is_path(data) or (isinstance(data, (list, tuple)) and bool(data) and all(_is_path(p) for p in data))
    if paths and (session is None or _is_path(session)):
        native = _strapcal.calibrate_input(data, session, prior, **settings)
    else:
        if paths:
            reader = {k: settings.pop(k) for k in list(settings) if k in _strapcal.reader_setting_names()}
            data = read(data, **reader)
        if _is_path(session):
            session = Session.load(session)
        native = _strapcal.calibrate_recording(_as_recording(data), session, prior, settings)
    r = Result(native)
    if raise_on_failure and not r.converged:
        raise CalibrationError(r.message, r)
    return r


def calibrate_thermal(inputs: Union[PathLike, Sequence[PathLike]], prior: Union[None, PathLike, dict] = None, *,
                      method: str = "norm-lm", thermal: Optional[dict] = None, raise_on_failure: bool = True,
                      **settings: Any) -> Result:
    """Thermal calibration (``strapcal calibrate --thermal``, docs/thermal.md), returning a Result
    with thermal terms (``.thermal``; apply it with ``temp_c``).

    inputs: session directories (or recordings) at several temperatures, or one session whose
    temperature changes through its rests (a ramp or a cycle: its rests calibrated in groups).
    thermal: the --thermal-* flags by name: bias_order, scale_factor_order (0, 1, 2 or "auto"),
    rate_term, reference_c (deg C), margin_c (deg C), group_positions, temperature_column.
    settings: the calibrate flags by name, as for calibrate(). A fit that stops (a weak thermal
    design names the term) raises Error with its message unless raise_on_failure=False (then None).
    """
    settings["method"] = method
    paths = [inputs] if _is_path(inputs) else list(inputs)
    status, message, text = _strapcal.calibrate_thermal(paths, prior, thermal or {}, **settings)
    if status != "converged":
        if raise_on_failure:
            raise Error(f"thermal calibration {status}: {message}")
        return None
    return Result.from_json(text, "thermal.json")


def fit_rest_noise(data: Any, session: Union[None, Session, PathLike] = None, prior: Union[None, PathLike, dict] = None,
                   *, use: str = "correlated", min_value_to_sd: float = 4.0, rate_tolerance: float = 0.01,
                   **settings: Any) -> dict:
    """The noise model of the rests (docs/theory.md §15.7): what ``calibrate`` fits to a recording's
    own rests for the covariance of its position means (``--position-noise``).

    Per channel, the rests' Allan variances pooled and white noise N, bias instability B and random
    walk K fitted; a term is taken from the rests where they determine it (the largest part of the
    pooled curve at some tau and at least ``min_value_to_sd`` of its 1-sigma), else from the prior;
    B and K where the prior gives them above 0 are the rests' fit and the prior's figure combined.
    data: as for calibrate() (a Simulation brings its session); session: its windows (trimmed by
    ``trim_s``, s), or None to detect the rests (the detector's settings by name, gravity_mps2).
    prior: factory values with noise figures (a file or dict like truth.json: white_noise_density
    rad/s/sqrt(Hz) | m/s^2/sqrt(Hz), bias_instability rad/s | m/s^2, random_walk rad/s/sqrt(s) |
    m/s^2/sqrt(s)); None: the session's nominal values. use: "correlated" (rests, else the prior),
    "rests" (never the prior) or "prior" (the prior's figures; the fit is still reported).
    Returns a dict: gyro and accel, each with white_noise_density, bias_instability, random_walk
    (3,) the figures used (in the unit of the samples: counts, i.e. counts/sqrt(Hz), counts,
    counts/sqrt(s)); fitted and fitted_sd (the rests' fit and its 1-sigma, per term, NaN where it gave
    none); source (per term, "rests", "prior", "unresolved" or "rests+prior" per axis: a slow term the
    prior gives, combined with the rests' fit by inverse variance, docs/theory.md (63)); determined (per term, True
    per axis where the rests determined it); rests, shortest_rest_s, longest_rest_s, noise_source,
    description; and rests [(start s, end s)], sample_rate_hz (Hz), skipped, report, full_report.
    """
    if isinstance(data, Simulation) and session is None:
        session = data.session
    if _is_path(session):
        session = Session.load(session)
    return _strapcal.fit_rest_noise(_as_recording(data), session, prior, settings, use, float(min_value_to_sd),
                                    float(rate_tolerance))


def allan(samples: Any, rate_hz: float, taus: str = "octave", unit: str = "rad/s",
          names: Optional[Sequence[str]] = None) -> Union[dict, list]:
    """Overlapping Allan deviation (``strapcal allan``) and the IEEE 952 noise terms.

    samples: (n,) or (n, channels) uniformly spaced rates in ``unit`` (rad/s or m/s^2 inside strapcal);
    rate_hz: the sample rate (Hz); taus: "octave", "decade", "all" or "<n>-per-decade".
    Returns per channel a dict: tau_s (s), adev, adev_low, adev_high (1-sigma bounds, unit), edf,
    n_clusters, terms {quantization (unit*s), white_noise_density (unit/sqrt(Hz)), bias_instability
    (unit), random_walk (unit/sqrt(s)), rate_ramp (unit/s)}, each {value, sd, tau_min_s, tau_max_s,
    unit}. One dict for 1-D samples, a list of dicts for 2-D.
    """
    a = _np.asarray(samples)
    out = _strapcal.allan(a, float(rate_hz), taus, unit, list(names or []))
    return out[0] if a.ndim == 1 else out


class Comparison:
    """Results compared channel by channel (``strapcal compare``): table(), to_json(), to_csv(), to_pandas()."""

    def __init__(self, table: str, json_text: str, csv: str):
        self._table, self._json, self._csv = table, json_text, csv

    def table(self) -> str:
        return self._table

    def to_json(self) -> str:
        return self._json

    def to_csv(self) -> str:
        return self._csv

    def to_pandas(self):
        import io

        import pandas as pd

        return pd.read_csv(io.StringIO(self._csv))

    def __str__(self) -> str:
        return self._table


def compare(results: Iterable[Union[Result, PathLike]], labels: Optional[Sequence[str]] = None,
            truth: Union[None, Simulation, PathLike, dict] = None) -> Comparison:
    """Compares calibration results of one IMU (scale factors in ppm, biases in deg/h and ug),
    and against the truth when given (a Simulation, truth.json or its dict)."""
    rs = [r._native if isinstance(r, Result) else Result.load(r)._native for r in results]
    tj = None
    if isinstance(truth, Simulation):
        tj = truth.truth_json
    elif isinstance(truth, dict):
        tj = _json.dumps(truth)
    elif truth is not None:
        with open(truth, encoding="utf-8") as f:
            tj = f.read()
    return Comparison(*_strapcal.compare(rs, list(labels or []), tj))


class BatchSummary(dict):
    """The summary of calibrate_many (summary.json's content: passed, failed, errors, units, ...);
    ``results`` the result (or failure) JSON of each unit, ``to_pandas()`` the summary table."""

    csv: str = ""
    results: list = []

    def to_pandas(self):
        import io

        import pandas as pd

        return pd.read_csv(io.StringIO(self.csv))


def calibrate_many(manifest: Union[PathLike, dict], out: Optional[PathLike] = None, jobs: int = 0,
                   retry_failed: bool = False,
                   progress: Optional[Callable[[int, int, int, float], None]] = None,
                   base_dir: Optional[PathLike] = None) -> BatchSummary:
    """Calibrates a production batch (``strapcal batch``, docs/batch.md) on ``jobs`` threads (0: all cores).

    manifest: a manifest file (relative paths from its directory) or its dict (relative paths from
    base_dir, default the current directory).
    out: the output directory (results, summary.csv, summary.json; units done there are skipped);
    None: nothing written. progress(done, total, not_passed, elapsed_s) is called after each unit.
    """
    js, csv, results = _strapcal.calibrate_many(manifest, "" if out is None else _os.fspath(out), jobs,
                                                retry_failed, progress,
                                                "" if base_dir is None else _os.fspath(base_dir))
    s = BatchSummary(_json.loads(js))
    s.csv = csv
    s.results = list(results)
    return s
