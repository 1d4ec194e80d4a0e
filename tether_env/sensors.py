"""Measurement models shared by every plant: noise, bias, sample rate, one random stream each.

A :class:`SensorSuite` is a list of :class:`Sensor` specifications. ``reset(seed_sequence)``
spawns one independent generator per sensor (``np.random.SeedSequence.spawn``), so switching a
sensor's noise off, or adding a sensor at the end, never changes what the other sensors draw.
Sensors with a rate below the environment's step rate hold their last sample in between.
"""

from dataclasses import dataclass

import numpy as np

from tether_env.sensor_kernels import measure_rows

__all__ = ["Sensor", "SensorBank", "SensorSuite"]


@dataclass(frozen=True)
class Sensor:
    """One sensor channel group.

    Parameters
    ----------
    name : str
        Key of the true value this sensor reads in the dict given to :meth:`SensorSuite.measure`.
    size : int
        Number of components.
    noise_std : float or array of shape (size,)
        Standard deviation of additive white Gaussian noise.
    bias : float or array of shape (size,)
        Constant additive bias.
    rate_hz : float or None
        Sample rate; None samples at every call of :meth:`SensorSuite.measure`.
    """

    name: str
    size: int = 1
    noise_std: float | tuple = 0.0
    bias: float | tuple = 0.0
    rate_hz: float | None = None

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"sensor {self.name!r}: size must be >= 1, got {self.size}")
        std = np.broadcast_to(np.asarray(self.noise_std, dtype=float), (self.size,))
        if not np.all(np.isfinite(std)) or np.any(std < 0):
            raise ValueError(f"sensor {self.name!r}: noise_std must be finite and >= 0")
        if self.rate_hz is not None and not self.rate_hz > 0:
            raise ValueError(f"sensor {self.name!r}: rate_hz must be > 0, got {self.rate_hz}")


class SensorSuite:
    """A set of sensors read together.

    ``measure(truth, t)`` returns the concatenated measurement vector in the order of the
    sensors, and ``fresh`` tells which sensors produced a new sample at this call.
    """

    def __init__(self, sensors):
        self.sensors = tuple(sensors)
        names = [s.name for s in self.sensors]
        if len(set(names)) != len(names):
            raise ValueError(f"sensor names must be unique, got {names}")
        self.size = sum(s.size for s in self.sensors)
        self._std = [np.broadcast_to(np.asarray(s.noise_std, float), (s.size,)) for s in sensors]
        self._bias = [np.broadcast_to(np.asarray(s.bias, float), (s.size,)) for s in sensors]
        self._rngs = None
        self._held = None
        self._next_sample_t = None
        self.fresh = np.zeros(len(self.sensors), dtype=bool)

    def reset(self, seed_sequence: np.random.SeedSequence):
        """Spawn one generator per sensor and forget held samples."""
        self._rngs = [np.random.default_rng(s) for s in seed_sequence.spawn(len(self.sensors))]
        self._held = [None] * len(self.sensors)
        self._next_sample_t = [-np.inf] * len(self.sensors)

    def measure(self, truth: dict, t: float) -> np.ndarray:
        """Sample every sensor due at time ``t`` (seconds or the plant's time unit)."""
        if self._rngs is None:
            raise RuntimeError("SensorSuite.measure called before reset")
        out = []
        for i, sensor in enumerate(self.sensors):
            due = t >= self._next_sample_t[i] - 1e-12
            self.fresh[i] = due
            if due:
                true = np.broadcast_to(np.asarray(truth[sensor.name], float), (sensor.size,))
                noise = self._std[i] * self._rngs[i].standard_normal(sensor.size)
                self._held[i] = true + self._bias[i] + noise
                if sensor.rate_hz is not None:
                    self._next_sample_t[i] = max(self._next_sample_t[i], t) + 1.0 / sensor.rate_hz
            out.append(self._held[i])
        return np.concatenate(out)


class SensorBank:
    """One :class:`SensorSuite` per environment of a batch, measured by one compiled kernel.

    Environment ``i`` reset with a seed sequence draws exactly what ``SensorSuite.reset`` and
    successive ``SensorSuite.measure`` calls with that seed sequence draw: the same spawned
    stream per sensor and the same sample times. Noise is drawn from each stream ``block``
    samples at a time (the same numbers, in the same order, as one draw per sample); a block is
    drawn as soon as the previous one is used up, which changes no stream's order.

    Parameters
    ----------
    sensors : sequence of Sensor
    num_envs : int
        Rows of the bank, one per environment.
    block : int
        Noise samples drawn from each stream at a time.
    """

    def __init__(self, sensors, num_envs: int, block: int = 256):
        self.suite = SensorSuite(sensors)
        self.sensors = self.suite.sensors
        self.num_envs = num_envs
        self.block = block
        n = len(self.sensors)
        self.slices = []
        start = 0
        for sensor in self.sensors:
            self.slices.append(slice(start, start + sensor.size))
            start += sensor.size
        self._sensor_of = np.repeat(np.arange(n), [s.size for s in self.sensors])
        self._channels = np.stack(
            [np.concatenate(self.suite._bias), np.concatenate(self.suite._std)]
        )
        # 1 / rate (the interval Python computes), 0 for a sensor sampled at every call.
        self._period = np.array(
            [0.0 if s.rate_hz is None else 1.0 / s.rate_hz for s in self.sensors]
        )
        self._rngs = [[None] * n for _ in range(num_envs)]
        self._noise = np.zeros((num_envs, block, self.suite.size))
        self._position = np.zeros((num_envs, n), dtype=np.int64)
        self._next_sample_t = np.full((num_envs, n), np.inf)
        self._held = np.full((num_envs, self.suite.size), np.nan)
        self.fresh = np.zeros((num_envs, n), dtype=bool)

    def reset(self, env: int, seed_sequence: np.random.SeedSequence):
        """Spawn environment ``env``'s generators (as SensorSuite.reset) and forget its samples."""
        self._rngs[env] = [np.random.default_rng(s) for s in seed_sequence.spawn(len(self.sensors))]
        for i in range(len(self.sensors)):
            self._refill(env, i)
        self._next_sample_t[env] = -np.inf
        self._held[env] = np.nan

    def _refill(self, env: int, i: int) -> None:
        """The next ``block`` samples of environment ``env``'s stream of sensor ``i``."""
        size = self.sensors[i].size
        self._noise[env, :, self.slices[i]] = self._rngs[env][i].standard_normal((self.block, size))
        self._position[env, i] = 0

    def measure(self, truth: dict, t, envs) -> np.ndarray:
        """Measurements of the environments ``envs`` at their times ``t``.

        ``truth[name]`` has shape (len(envs), size) or (len(envs),); returns (len(envs), size).
        """
        envs = np.asarray(envs)
        rows = [
            np.asarray(truth[s.name], dtype=float).reshape(len(envs), s.size) for s in self.sensors
        ]
        return self.measure_rows(np.concatenate(rows, axis=1), t, envs)

    def measure_rows(self, truth, t, envs) -> np.ndarray:
        """As :meth:`measure` with the truth as one array.

        Parameters
        ----------
        truth : ndarray, shape (len(envs), size)
            True values of every channel, in the order of the concatenated measurement.
        t : array_like, shape (len(envs),)
        envs : array_like of int, shape (len(envs),)
            Rows of the bank (distinct).

        Returns
        -------
        ndarray, shape (len(envs), size)
        """
        envs = np.ascontiguousarray(envs, dtype=np.int64)
        t = np.ascontiguousarray(t, dtype=np.float64)
        truth = np.ascontiguousarray(truth, dtype=np.float64)
        out = np.empty_like(truth)
        used_up = measure_rows(
            truth, t, envs, self._sensor_of, self._channels, self._period, self._noise,
            self._held, self._position, self._next_sample_t, self.fresh, out,
        )  # fmt: skip
        if used_up:
            for env, i in np.argwhere(self._position[envs] == self.block):
                self._refill(envs[env], i)
        return out
