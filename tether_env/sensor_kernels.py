"""Compiled (numba) kernel of :class:`tether_env.sensors.SensorBank`: one call samples every
sensor of every row.

The bank's state lives in arrays the kernel updates in place; drawing the noise stays in
Python (each sensor's own generator), block by block. The arithmetic is the reference's
(:class:`tether_env.sensors.SensorSuite`), operation for operation: truth plus bias, plus the
standard deviation times the stream's next normal sample; a sensor with a rate holds its sample
until ``max(next sample time, t) + 1 / rate``.
"""

from numba import njit

__all__ = ["measure_rows"]

_JIT = {"cache": True, "error_model": "numpy"}  # IEEE results (inf, nan), no Python exceptions


@njit(**_JIT)
def measure_rows(
    truth, t, envs, sensor_of, channels, period, noise, held, position, next_t, fresh, out
):
    """Sample the sensors due at ``t[r]`` in bank row ``envs[r]`` and write every row's
    measurement (fresh or held) to ``out``.

    Parameters
    ----------
    truth : ndarray, shape (R, C)
        True value of each of the C channels (the sensors' components, concatenated).
    t : ndarray, shape (R,)
    envs : ndarray of int64, shape (R,)
        Bank rows (distinct).
    sensor_of : ndarray of int64, shape (C,)
        Sensor of each channel.
    channels : ndarray, shape (2, C)
        Bias and noise standard deviation of each channel.
    period : ndarray, shape (S,)
        Sampling interval of each sensor, 0 for one sampled at every call.
    noise : ndarray, shape (E, block, C)
        Each row's current block of normal samples per channel.
    held, position, next_t, fresh : ndarray
        Bank state, updated in place: held measurement (E, C), index of each stream's next
        sample in its block (E, S), next sample time (E, S), sampled at this call (E, S).
    out : ndarray, shape (R, C)

    Returns
    -------
    int
        Number of streams whose block is used up (``position == block``): the caller draws
        their next block before the next call.
    """
    n_sensors = period.shape[0]
    block = noise.shape[1]
    used_up = 0
    for r in range(envs.shape[0]):
        e = envs[r]
        tr = t[r]
        for s in range(n_sensors):
            due = tr >= next_t[e, s] - 1e-12
            fresh[e, s] = due
            if due and period[s] > 0.0:
                last = next_t[e, s]
                next_t[e, s] = (last if last > tr else tr) + period[s]
        for c in range(sensor_of.shape[0]):
            s = sensor_of[c]
            if fresh[e, s]:
                sample = noise[e, position[e, s], c]
                held[e, c] = (truth[r, c] + channels[0, c]) + channels[1, c] * sample
            out[r, c] = held[e, c]
        for s in range(n_sensors):
            if fresh[e, s]:
                position[e, s] += 1
                if position[e, s] == block:
                    used_up += 1
    return used_up
