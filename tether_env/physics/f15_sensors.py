"""Sensor suites of the F-15-like plant (definitions for :class:`tether_env.sensors.SensorSuite`).

Each sensor reads one entry of the truth dict made by :func:`sensor_truth` from the plant's
measurement function. The noise levels are those of a typical air-data computer and a
tactical-grade inertial unit (1 sigma):

==============  ========  ===============  =======================================
sensor          size      noise            note
==============  ========  ===============  =======================================
airspeed        1         1.0 ft/s         true airspeed from the air-data computer
alpha, beta     1 each    0.1 deg          vanes (absent from the degraded suite)
body_rates      3         0.05 deg/s       rate gyros
attitude        3         0.1, 0.1, 0.5°   roll, pitch, heading from the AHRS
altitude        1         10 ft            barometric
specific_force  3         0.01 g           accelerometers (absent from degraded)
==============  ========  ===============  =======================================

The full suite samples at every environment step; the degraded suite at 10 Hz.
"""

import numpy as np

from tether_env.sensors import Sensor

__all__ = ["DEGRADED_SUITE", "FULL_SUITE", "SENSOR_SUITES", "sensor_layout", "sensor_truth"]

_DEG = np.pi / 180.0
_G = 32.174049

_SENSORS = {
    "airspeed": Sensor("airspeed", 1, noise_std=1.0),
    "alpha": Sensor("alpha", 1, noise_std=0.1 * _DEG),
    "beta": Sensor("beta", 1, noise_std=0.1 * _DEG),
    "body_rates": Sensor("body_rates", 3, noise_std=0.05 * _DEG),
    "attitude": Sensor("attitude", 3, noise_std=(0.1 * _DEG, 0.1 * _DEG, 0.5 * _DEG)),
    "altitude": Sensor("altitude", 1, noise_std=10.0),
    "specific_force": Sensor("specific_force", 3, noise_std=0.01 * _G),
}
FULL_SUITE = tuple(_SENSORS.values())
DEGRADED_SUITE = tuple(
    Sensor(s.name, s.size, s.noise_std, s.bias, rate_hz=10.0)
    for s in FULL_SUITE
    if s.name in ("airspeed", "body_rates", "attitude", "altitude")
)
SENSOR_SUITES = {"full": FULL_SUITE, "degraded": DEGRADED_SUITE}


def sensor_truth(y) -> dict:
    """Truth dict for the sensors from :meth:`F15Plant.h` output (..., 13)."""
    y = np.asarray(y)
    return {
        "airspeed": y[..., 0],
        "alpha": y[..., 1],
        "beta": y[..., 2],
        "body_rates": y[..., 3:6],
        "attitude": y[..., 6:9],
        "altitude": y[..., 9],
        "specific_force": y[..., 10:13],
    }


def sensor_layout(sensors) -> dict:
    """Slice of each sensor in the concatenated measurement vector."""
    layout, start = {}, 0
    for sensor in sensors:
        layout[sensor.name] = slice(start, start + sensor.size)
        start += sensor.size
    return layout
