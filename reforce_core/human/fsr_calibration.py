"""FSR calibration: raw ADC counts -> fingertip normal force in Newtons, per finger.

The sensor: a force-sensitive resistor R_fsr in a voltage divider with a fixed
resistor R_m into an ADC, so ``counts = c_fs * R_m / (R_m + R_fsr)`` with
``c_fs`` the full-scale counts (4096 for a 12-bit ADC). The FSR's conductance
``1/R_fsr`` rises roughly in proportion to force over its working range, which
makes the divider ratio ``x = c / (c_fs - c)`` (= R_m / R_fsr) roughly
proportional to force. Real FSRs bend away from proportional (a power law
with an exponent near 1) and read differently while loading and unloading
(hysteresis), so the curve fitted here is the divider model with a monotone
power refinement::

    F(c) = gain_n * x(c) ** exponent + offset_n,   x(c) = c / (full_scale_counts - c)

with ``gain_n > 0`` and ``exponent > 0`` (strictly increasing in c). The fit
uses loading and unloading rows together (the curve runs between the two
branches) and reports the hysteresis width: the largest and mean force gap
between curves fitted to each branch alone, over the counts both cover.

Readings at or above ``saturation_counts`` are flagged as saturated (the
divider is so steep there that one count is many newtons, and at the ADC rail
the force is unknown); ``counts_to_newtons`` clamps them to that count, so a
saturated finger reads the force at the saturation count (a lower bound).
Tare (``FsrCalibration.tared``) subtracts a per-finger offset in N measured
with no load; it is runtime state and is not written to the YAML.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from reforce_core.human.fsr_protocol import ADC_MAX_COUNTS

DEFAULT_FULL_SCALE_COUNTS = float(ADC_MAX_COUNTS + 1)
"""c_fs of a 12-bit ADC: the divider ratio's pole, counts."""
DEFAULT_SATURATION_COUNTS = 4050
"""About 99 % of the ADC range: at or above it a reading is flagged saturated, counts."""
MODEL = "F = gain_n * (c / (full_scale_counts - c)) ** exponent + offset_n"
YAML_KEY = "fsr_calibration"
_EXPONENT_RANGE = (0.2, 4.0)
_LOADING_WORDS = {"load": True, "loading": True, "up": True, "unload": False, "unloading": False, "down": False}


@dataclass(frozen=True)
class FsrCurve:
    """One finger's counts -> N curve (see the module docstring for the model).

    ``gain_n`` N (> 0), ``exponent`` (> 0), ``offset_n`` N, ``full_scale_counts``
    the divider pole (> ``saturation_counts``), ``saturation_counts`` the
    reading flagged saturated, counts. ``calibrated_counts`` (lo, hi): the range
    the fit saw (outside it the curve extrapolates), or None.
    """

    gain_n: float
    exponent: float
    offset_n: float = 0.0
    full_scale_counts: float = DEFAULT_FULL_SCALE_COUNTS
    saturation_counts: int = DEFAULT_SATURATION_COUNTS
    calibrated_counts: tuple[float, float] | None = None

    def __post_init__(self):
        for name in ("gain_n", "exponent", "offset_n", "full_scale_counts"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"FSR curve {name} must be finite, got {getattr(self, name)}")
        if not self.gain_n > 0:
            raise ValueError(f"FSR curve gain_n must be > 0 N (a monotone curve), got {self.gain_n}")
        if not self.exponent > 0:
            raise ValueError(f"FSR curve exponent must be > 0 (a monotone curve), got {self.exponent}")
        if not 0 < self.saturation_counts < self.full_scale_counts:
            raise ValueError(f"need 0 < saturation_counts ({self.saturation_counts}) < full_scale_counts "
                             f"({self.full_scale_counts})")
        if self.calibrated_counts is not None:
            lo, hi = (float(v) for v in self.calibrated_counts)
            object.__setattr__(self, "calibrated_counts", (lo, hi))

    def newtons(self, counts) -> np.ndarray:
        """Force, N, of ``counts`` (any shape; clamped to 0..saturation_counts)."""
        c = np.clip(np.asarray(counts, dtype=np.float64), 0.0, float(self.saturation_counts))
        ratio = c / (self.full_scale_counts - c)
        return self.gain_n * ratio**self.exponent + self.offset_n

    def to_dict(self) -> dict:
        out = {"gain_n": float(self.gain_n), "exponent": float(self.exponent), "offset_n": float(self.offset_n),
               "full_scale_counts": float(self.full_scale_counts), "saturation_counts": int(self.saturation_counts)}
        if self.calibrated_counts is not None:
            out["calibrated_counts"] = [float(v) for v in self.calibrated_counts]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "FsrCurve":
        known = {"gain_n", "exponent", "offset_n", "full_scale_counts", "saturation_counts", "calibrated_counts"}
        missing = {"gain_n", "exponent"} - set(data)
        if missing:
            raise ValueError(f"FSR curve lacks {', '.join(sorted(missing))}")
        values = {k: v for k, v in data.items() if k in known}
        if "calibrated_counts" in values and values["calibrated_counts"] is not None:
            values["calibrated_counts"] = tuple(values["calibrated_counts"])
        for key in ("gain_n", "exponent", "offset_n", "full_scale_counts"):
            if key in values:
                values[key] = float(values[key])
        if "saturation_counts" in values:
            values["saturation_counts"] = int(values["saturation_counts"])
        return cls(**values)


@dataclass(frozen=True)
class FsrCalibration:
    """Per-finger FSR curves in finger order, plus a runtime tare offset (N per finger).

    ``fit_report``: per finger, what the fit measured (rms and max residual N,
    hysteresis width N, rows); written to and read from the YAML, not used to convert.
    """

    finger_names: tuple[str, ...]
    curves: tuple[FsrCurve, ...]
    tare_n: tuple[float, ...] | None = None
    fit_report: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        names, curves = tuple(self.finger_names), tuple(self.curves)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"FSR calibration needs distinct finger names, got {list(names)}")
        if len(curves) != len(names):
            raise ValueError(f"FSR calibration has {len(curves)} curves for {len(names)} fingers")
        tare = (0.0,) * len(names) if self.tare_n is None else tuple(float(v) for v in self.tare_n)
        if len(tare) != len(names) or not all(np.isfinite(tare)):
            raise ValueError(f"tare_n must be {len(names)} finite values, got {list(tare)}")
        object.__setattr__(self, "finger_names", names)
        object.__setattr__(self, "curves", curves)
        object.__setattr__(self, "tare_n", tare)

    @property
    def n_fingers(self) -> int:
        return len(self.finger_names)

    def check_fingers(self, finger_names: Sequence[str]) -> None:
        """Raise ValueError unless the calibration's fingers are ``finger_names`` in that order."""
        if tuple(finger_names) != self.finger_names:
            raise ValueError(f"FSR calibration is for fingers {list(self.finger_names)}, the hand has "
                             f"{list(finger_names)}")

    def _counts(self, counts) -> np.ndarray:
        c = np.asarray(counts, dtype=np.float64)
        if c.ndim == 0 or c.shape[-1] != self.n_fingers:
            raise ValueError(f"FSR counts must end in {self.n_fingers} fingers, got shape {list(c.shape)}")
        return c

    def untared_newtons(self, counts) -> np.ndarray:
        """Forces [..., F] N of counts [..., F], without the tare offset."""
        c = self._counts(counts)
        return np.stack([curve.newtons(c[..., i]) for i, curve in enumerate(self.curves)], axis=-1)

    def counts_to_newtons(self, counts) -> np.ndarray:
        """Fingertip normal forces [..., F] N (finger order, tare subtracted) of counts [..., F]."""
        return self.untared_newtons(counts) - np.asarray(self.tare_n)

    def saturated(self, counts) -> np.ndarray:
        """bool [..., F]: the reading is at or above its finger's ``saturation_counts``."""
        c = self._counts(counts)
        limits = np.array([curve.saturation_counts for curve in self.curves], dtype=np.float64)
        return c >= limits

    def tared(self, counts_window) -> "FsrCalibration":
        """A copy whose tare is the mean untared force of ``counts_window`` ([K, F] or [F] counts, no load)."""
        window = self._counts(counts_window).reshape(-1, self.n_fingers)
        if window.shape[0] == 0:
            raise ValueError("tare needs at least one sample")
        return replace(self, tare_n=tuple(self.untared_newtons(window).mean(axis=0).tolist()))

    def to_dict(self) -> dict:
        fingers = {}
        for name, curve in zip(self.finger_names, self.curves):
            fingers[name] = curve.to_dict()
            if name in self.fit_report:
                fingers[name]["fit"] = dict(self.fit_report[name])
        return {YAML_KEY: {"model": MODEL, "finger_names": list(self.finger_names), "fingers": fingers}}

    @classmethod
    def from_dict(cls, data: dict) -> "FsrCalibration":
        if not isinstance(data, dict) or YAML_KEY not in data:
            raise ValueError(f"an FSR calibration needs a top-level {YAML_KEY!r} mapping")
        body = data[YAML_KEY]
        names = tuple(body.get("finger_names") or ())
        fingers = body.get("fingers") or {}
        missing = [n for n in names if n not in fingers]
        if missing:
            raise ValueError(f"FSR calibration lists fingers without a curve: {', '.join(missing)}")
        curves = tuple(FsrCurve.from_dict(fingers[n]) for n in names)
        report = {n: dict(fingers[n]["fit"]) for n in names if isinstance(fingers[n].get("fit"), dict)}
        return cls(finger_names=names, curves=curves, fit_report=report)

    def to_yaml(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        return path

    @classmethod
    def from_yaml(cls, path) -> "FsrCalibration":
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"FSR calibration file not found: {path}")
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML ({err})") from err
        try:
            return cls.from_dict(data)
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: {err}") from err


# ------------------------------------------------------------------ fitting
@dataclass(frozen=True)
class FsrFit:
    """One finger's fit: the ``curve``, per-row ``residuals_n`` (measured - fitted, N), the
    ``loading`` flag per row, and the hysteresis width (max and mean N; NaN when a branch has
    fewer than 4 rows or the branches share no counts)."""

    curve: FsrCurve
    counts: np.ndarray
    loads_n: np.ndarray
    loading: np.ndarray
    residuals_n: np.ndarray
    hysteresis_max_n: float
    hysteresis_mean_n: float
    loading_curve: FsrCurve | None = None
    unloading_curve: FsrCurve | None = None

    @property
    def rms_residual_n(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_n**2)))

    @property
    def max_residual_n(self) -> float:
        return float(np.max(np.abs(self.residuals_n)))

    def report(self) -> dict:
        """What the YAML's ``fit`` entry holds."""
        return {"rows": int(self.counts.size), "loading_rows": int(self.loading.sum()),
                "rms_residual_n": round(self.rms_residual_n, 6), "max_residual_n": round(self.max_residual_n, 6),
                "hysteresis_max_n": _rounded(self.hysteresis_max_n), "hysteresis_mean_n": _rounded(self.hysteresis_mean_n)}


def _rounded(value: float):
    return None if not np.isfinite(value) else round(float(value), 6)


def infer_loading(loads_n) -> np.ndarray:
    """bool [K]: True where the load rose to this row (rows in recording order); a tie keeps the last direction."""
    loads = np.asarray(loads_n, dtype=np.float64)
    out = np.ones(loads.shape, dtype=bool)
    direction = True
    for k in range(1, loads.size):
        if loads[k] > loads[k - 1]:
            direction = True
        elif loads[k] < loads[k - 1]:
            direction = False
        out[k] = direction
    return out


def _linear_fit(ratio: np.ndarray, loads: np.ndarray, exponent: float) -> tuple[float, float, float]:
    basis = np.column_stack([ratio**exponent, np.ones_like(ratio)])
    (gain, offset), *_ = np.linalg.lstsq(basis, loads, rcond=None)
    sse = float(np.sum((basis @ np.array([gain, offset]) - loads) ** 2))
    return float(gain), float(offset), sse


def _fit_curve(counts: np.ndarray, loads: np.ndarray, full_scale_counts: float, saturation_counts: int) -> FsrCurve:
    """Least squares in N: the exponent by a log grid then golden-section search, gain and offset linear."""
    ratio = counts / (full_scale_counts - counts)

    def cost(log_exponent: float) -> float:
        gain, _, sse = _linear_fit(ratio, loads, float(np.exp(log_exponent)))
        return sse if gain > 0 else np.inf

    lo, hi = (np.log(v) for v in _EXPONENT_RANGE)
    grid = np.linspace(lo, hi, 61)
    costs = np.array([cost(g) for g in grid])
    if not np.any(np.isfinite(costs)):
        raise ValueError("no increasing counts -> force curve fits these pairs (does force fall as counts rise?)")
    best = int(np.argmin(costs))
    a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - golden * (b - a), a + golden * (b - a)
    for _ in range(60):
        if cost(c) < cost(d):
            b = d
        else:
            a = c
        c, d = b - golden * (b - a), a + golden * (b - a)
    exponent = float(np.exp(0.5 * (a + b)))
    if cost(np.log(exponent)) > costs[best]:
        exponent = float(np.exp(grid[best]))
    gain, offset, _ = _linear_fit(ratio, loads, exponent)
    return FsrCurve(gain_n=gain, exponent=exponent, offset_n=offset, full_scale_counts=full_scale_counts,
                    saturation_counts=saturation_counts, calibrated_counts=(float(counts.min()), float(counts.max())))


def fit_fsr_calibration(counts, loads_n, loading=None, *, full_scale_counts: float = DEFAULT_FULL_SCALE_COUNTS,
                        saturation_counts: int = DEFAULT_SATURATION_COUNTS) -> FsrFit:
    """Fit one finger's curve to K (counts, known load N) rows, loading and unloading together.

    ``loading``: bool [K], True for rows recorded while the load rose; None infers it
    from the load sequence (rows in recording order). Rows at or above
    ``saturation_counts`` carry no force information and are left out. Raises
    ValueError for fewer than 4 usable rows, non-finite values, negative loads or
    counts outside 0..``full_scale_counts``.
    """
    c = np.asarray(counts, dtype=np.float64).ravel()
    f = np.asarray(loads_n, dtype=np.float64).ravel()
    if c.shape != f.shape:
        raise ValueError(f"counts ({c.size}) and loads ({f.size}) differ in length")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(f))):
        raise ValueError("counts and loads must be finite")
    if np.any(f < 0):
        raise ValueError("known loads must be >= 0 N")
    if np.any(c < 0) or np.any(c >= full_scale_counts):
        raise ValueError(f"counts must be in 0..{full_scale_counts:g}")
    flags = infer_loading(f) if loading is None else np.asarray(loading, dtype=bool).ravel()
    if flags.shape != c.shape:
        raise ValueError(f"loading flags ({flags.size}) and rows ({c.size}) differ in length")
    keep = c < saturation_counts
    c, f, flags = c[keep], f[keep], flags[keep]
    if c.size < 4:
        raise ValueError(f"a fit needs at least 4 rows below saturation ({saturation_counts} counts), got {c.size}")
    if np.ptp(c) == 0:
        raise ValueError("all rows have the same counts: nothing to fit")
    curve = _fit_curve(c, f, full_scale_counts, saturation_counts)
    residuals = f - curve.newtons(c)
    branches = [None, None]
    width_max = width_mean = float("nan")
    if flags.sum() >= 4 and (~flags).sum() >= 4 and np.ptp(c[flags]) > 0 and np.ptp(c[~flags]) > 0:
        try:
            branches = [_fit_curve(c[sel], f[sel], full_scale_counts, saturation_counts) for sel in (flags, ~flags)]
        except ValueError:
            branches = [None, None]
        lo = max(c[flags].min(), c[~flags].min())
        hi = min(c[flags].max(), c[~flags].max())
        if branches[0] is not None and hi > lo:
            grid = np.linspace(lo, hi, 200)
            gap = np.abs(branches[1].newtons(grid) - branches[0].newtons(grid))
            width_max, width_mean = float(gap.max()), float(gap.mean())
    return FsrFit(curve=curve, counts=c, loads_n=f, loading=flags, residuals_n=residuals,
                  hysteresis_max_n=width_max, hysteresis_mean_n=width_mean,
                  loading_curve=branches[0], unloading_curve=branches[1])


def calibration_from_fits(finger_names: Sequence[str], fits: Sequence[FsrFit]) -> FsrCalibration:
    """An ``FsrCalibration`` of per-finger fits (in ``finger_names`` order), with their fit reports."""
    names = tuple(finger_names)
    return FsrCalibration(finger_names=names, curves=tuple(fit.curve for fit in fits),
                          fit_report={n: fit.report() for n, fit in zip(names, fits)})


# ------------------------------------------------------------------ pairs files
@dataclass(frozen=True)
class FsrPairs:
    """Recorded calibration rows of one finger, in recording order: counts, load N, loading flag (or None)."""

    counts: np.ndarray
    loads_n: np.ndarray
    loading: np.ndarray | None


def read_pairs_csv(path) -> dict[str, FsrPairs]:
    """Rows of a CSV with header ``finger,counts,load_n`` and optionally ``direction``
    (load/unload, loading/unloading or up/down), grouped by finger in file order.

    Raises ValueError naming the line of a bad row.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pairs file not found: {path}")
    rows: dict[str, list[tuple[float, float, bool | None]]] = {}
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in (reader.fieldnames or [])]
        if not {"finger", "counts", "load_n"} <= set(header):
            raise ValueError(f"{path}: header must name finger,counts,load_n (and optionally direction), got {header}")
        has_direction = "direction" in header
        for line_no, row in enumerate(reader, start=2):
            row = {k.strip(): (v or "").strip() for k, v in row.items() if k is not None}
            try:
                counts, load = float(row["counts"]), float(row["load_n"])
            except ValueError:
                raise ValueError(f"{path}:{line_no}: counts and load_n must be numbers, got {row}") from None
            direction = None
            if has_direction and row.get("direction"):
                word = row["direction"].lower()
                if word not in _LOADING_WORDS:
                    raise ValueError(f"{path}:{line_no}: direction must be one of {sorted(_LOADING_WORDS)}, got {word!r}")
                direction = _LOADING_WORDS[word]
            if not row["finger"]:
                raise ValueError(f"{path}:{line_no}: empty finger name")
            rows.setdefault(row["finger"], []).append((counts, load, direction))
    if not rows:
        raise ValueError(f"{path}: no rows")
    out = {}
    for finger, items in rows.items():
        directions = [d for _, _, d in items]
        loading = None
        if all(d is not None for d in directions):
            loading = np.array(directions, dtype=bool)
        elif any(d is not None for d in directions):
            raise ValueError(f"{path}: finger {finger!r} has a direction on some rows but not all")
        out[finger] = FsrPairs(np.array([c for c, _, _ in items]), np.array([f for _, f, _ in items]), loading)
    return out


def write_pairs_csv(path, pairs: dict[str, FsrPairs]) -> Path:
    """Write rows in the layout ``read_pairs_csv`` reads (direction column when every finger has flags)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with_direction = all(p.loading is not None for p in pairs.values())
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["finger", "counts", "load_n"] + (["direction"] if with_direction else []))
        for finger, p in pairs.items():
            for k in range(p.counts.size):
                row = [finger, f"{p.counts[k]:g}", f"{p.loads_n[k]:.6g}"]
                if with_direction:
                    row.append("load" if p.loading[k] else "unload")
                writer.writerow(row)
    return path


def fit_pairs(pairs: dict[str, FsrPairs], finger_names: Sequence[str], **fit_kwargs) -> tuple[FsrCalibration, list[FsrFit]]:
    """Fit every finger of ``finger_names`` from ``pairs``; ValueError names fingers without rows or unknown ones."""
    names = tuple(finger_names)
    missing = [n for n in names if n not in pairs]
    unknown = [n for n in pairs if n not in names]
    if missing or unknown:
        raise ValueError(f"pairs must cover exactly the fingers {list(names)}: "
                         f"missing {missing or 'none'}, unknown {unknown or 'none'}")
    fits = []
    for name in names:
        p = pairs[name]
        try:
            fits.append(fit_fsr_calibration(p.counts, p.loads_n, p.loading, **fit_kwargs))
        except ValueError as err:
            raise ValueError(f"finger {name}: {err}") from None
    return calibration_from_fits(names, fits), fits
