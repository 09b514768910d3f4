"""Ground truth of the synthetic glove's fingertip FSRs: force (N) -> raw ADC counts.

The model a calibration has to undo, one sensor per fingertip (finger order):

1. **Hysteresis.** An FSR reads lower while it is being loaded than while it is being unloaded.
   Modelled as a play (backlash) operator on the force, relative to it: the force the sensor
   "feels", ``F_eff``, stays inside ``[F (1 - h/2), F (1 + h/2)]`` and only moves when pushed by an
   edge, so a rising force reads ``F (1 - h/2)`` (loading branch), a falling one ``F (1 + h/2)``
   (unloading branch) and the two meet at zero. ``h``: ``hysteresis_fraction``.
2. **Conductance ~ force above an activation threshold.** Below ``activation_n`` the FSR is open
   (no conductance); above it ``G = sensitivity_s_per_n * (F_eff - activation_n)`` siemens. Each
   sensor's sensitivity differs from the nominal one by a seeded factor (``sensitivity_spread``),
   which is why calibration is per finger.
3. **Voltage divider into a 12-bit ADC.** The FSR sits between the supply and the ADC input, a
   fixed resistor ``divider_resistance_ohm`` to ground, so ``V/Vcc = R_m G / (1 + R_m G)``, and
   ``counts = (adc_max_counts) * V/Vcc``: nonlinear in force, compressing towards full scale.
4. **Noise, quantisation, saturation.** Gaussian noise of ``noise_counts`` (std, counts), rounding
   to integers and clipping to ``0..adc_max_counts`` (4095: the reading saturates).

Everything is seeded: a ``FsrSensorModel`` with the same config and seed gives the same counts.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from reforce_core.human.fsr_protocol import ADC_MAX_COUNTS


@dataclass(frozen=True)
class FsrSensorConfig:
    """Parameters of the FSR model (see the module docstring). Forces N, conductance S, resistance ohm."""

    activation_n: float = 0.05
    sensitivity_s_per_n: float = 1.0e-4        # 1 N above activation: 10 kOhm
    sensitivity_spread: float = 0.15           # per-sensor factor drawn uniformly in [1 - s, 1 + s]
    divider_resistance_ohm: float = 10_000.0
    hysteresis_fraction: float = 0.10
    noise_counts: float = 3.0
    adc_max_counts: int = ADC_MAX_COUNTS

    def __post_init__(self):
        if not (np.isfinite(self.activation_n) and self.activation_n >= 0):
            raise ValueError(f"activation_n must be a finite force >= 0 N, got {self.activation_n}")
        if not (np.isfinite(self.sensitivity_s_per_n) and self.sensitivity_s_per_n > 0):
            raise ValueError(f"sensitivity_s_per_n must be positive (S/N), got {self.sensitivity_s_per_n}")
        if not 0 <= self.sensitivity_spread < 1:
            raise ValueError(f"sensitivity_spread must be in [0, 1), got {self.sensitivity_spread}")
        if not (np.isfinite(self.divider_resistance_ohm) and self.divider_resistance_ohm > 0):
            raise ValueError(f"divider_resistance_ohm must be positive, got {self.divider_resistance_ohm}")
        if not 0 <= self.hysteresis_fraction < 1:
            raise ValueError(f"hysteresis_fraction must be in [0, 1), got {self.hysteresis_fraction}")
        if not (np.isfinite(self.noise_counts) and self.noise_counts >= 0):
            raise ValueError(f"noise_counts must be >= 0, got {self.noise_counts}")
        if int(self.adc_max_counts) != self.adc_max_counts or self.adc_max_counts < 1:
            raise ValueError(f"adc_max_counts must be a positive integer, got {self.adc_max_counts}")

    def to_dict(self) -> dict:
        return asdict(self)


class FsrSensorModel:
    """``n_sensors`` FSRs with seeded per-sensor sensitivities; ``counts(forces)`` over a time series."""

    def __init__(self, n_sensors: int, config: FsrSensorConfig = FsrSensorConfig(), seed: int = 0):
        if int(n_sensors) != n_sensors or n_sensors < 1:
            raise ValueError(f"n_sensors must be a positive integer, got {n_sensors}")
        self.n_sensors = int(n_sensors)
        self.config = config
        self.seed = int(seed)
        draw = np.random.default_rng([self.seed, 0])
        spread = config.sensitivity_spread
        self.sensitivity_s_per_n = config.sensitivity_s_per_n * draw.uniform(1 - spread, 1 + spread, self.n_sensors)
        """Each sensor's conductance per Newton above activation (S/N), [n_sensors]."""
        self._noise = np.random.default_rng([self.seed, 1])

    # ---------------------------------------------------------------- physics
    def hysteresis(self, forces_n: np.ndarray, initial_n: np.ndarray | None = None) -> np.ndarray:
        """The force each sensor feels (N), [T, n]: the relative play operator over ``forces_n`` [T, n] N.

        ``initial_n`` [n] is the felt force before the first sample (default: the loading branch of
        the first sample, as after rising from rest).
        """
        forces = self._check_forces(forces_n)
        h = self.config.hysteresis_fraction
        low, high = forces * (1 - h / 2), forces * (1 + h / 2)
        felt = np.empty_like(forces)
        state = low[0].copy() if initial_n is None else np.asarray(initial_n, dtype=float).copy()
        for k in range(forces.shape[0]):
            state = np.clip(state, low[k], high[k])
            felt[k] = state
        return felt

    def expected_counts(self, felt_n: np.ndarray, sensors: np.ndarray | None = None) -> np.ndarray:
        """Noise-free, unquantised ADC reading (counts, float) of the felt force ``felt_n`` [..., n] N."""
        felt = np.asarray(felt_n, dtype=float)
        sensitivity = self.sensitivity_s_per_n if sensors is None else self.sensitivity_s_per_n[sensors]
        conductance = sensitivity * np.maximum(felt - self.config.activation_n, 0.0)
        x = self.config.divider_resistance_ohm * conductance
        return self.config.adc_max_counts * x / (1.0 + x)

    def counts(self, forces_n: np.ndarray, *, noise: bool = True) -> np.ndarray:
        """ADC counts (int32, 0..adc_max_counts), [T, n], of the force time series ``forces_n`` [T, n] N.

        Applies hysteresis along time, the divider, noise (unless ``noise=False``; successive calls
        draw successive noise from the seeded stream), rounding and saturation.
        """
        value = self.expected_counts(self.hysteresis(forces_n))
        if noise and self.config.noise_counts > 0:
            value = value + self._noise.normal(0.0, self.config.noise_counts, value.shape)
        return np.clip(np.rint(value), 0, self.config.adc_max_counts).astype(np.int32)

    def saturation_force_n(self, fraction: float = 0.99) -> np.ndarray:
        """Felt force (N) per sensor at which the noise-free reading reaches ``fraction`` of full scale."""
        x = fraction / (1.0 - fraction)
        return self.config.activation_n + x / (self.config.divider_resistance_ohm * self.sensitivity_s_per_n)

    def _check_forces(self, forces_n) -> np.ndarray:
        forces = np.asarray(forces_n, dtype=float)
        if forces.ndim == 1 and self.n_sensors == 1:
            forces = forces[:, None]
        if forces.ndim != 2 or forces.shape[1] != self.n_sensors or forces.shape[0] == 0:
            raise ValueError(f"forces must have shape [T, {self.n_sensors}] (N) with T >= 1, got {list(forces.shape)}")
        if not np.all(np.isfinite(forces)):
            raise ValueError("forces contain NaN or infinite values")
        return np.maximum(forces, 0.0)   # an FSR cannot be pulled


# ------------------------------------------------------------------ calibration rig
def calibration_load_schedule(max_load_n: float = 4.0, n_levels: int = 12, samples_per_level: int = 20) -> np.ndarray:
    """Known loads of a calibration run (N), [K]: a staircase up to ``max_load_n`` and back down, each level
    held for ``samples_per_level`` samples, so the pairs cover both hysteresis branches."""
    if not (max_load_n > 0 and n_levels >= 2 and samples_per_level >= 1):
        raise ValueError("max_load_n must be > 0, n_levels >= 2 and samples_per_level >= 1")
    up = np.linspace(0.0, max_load_n, n_levels)
    levels = np.concatenate([up, up[-2::-1]])
    return np.repeat(levels, samples_per_level)


def calibration_pairs(model: FsrSensorModel, loads_n: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(counts [K, n] int, loads [K] N): what a calibration rig records when every sensor carries the
    known loads ``loads_n`` (default: ``calibration_load_schedule()``) in turn."""
    loads = calibration_load_schedule() if loads_n is None else np.asarray(loads_n, dtype=float)
    if loads.ndim != 1 or loads.size == 0:
        raise ValueError(f"loads_n must be a non-empty 1-D array (N), got shape {list(loads.shape)}")
    counts = model.counts(np.repeat(loads[:, None], model.n_sensors, axis=1))
    return counts, loads
