"""Scheduled, seedable faults shared by the plants: actuators, plant damage and sensors.

A :class:`Fault` says what fails, how, when (a fixed onset or a uniform draw) and for how long.
A :class:`FaultSchedule` holds the faults of one episode: ``reset(seed_sequence)`` spawns one
random stream per fault (``SeedSequence.spawn``), so the onset of one fault, or the extra noise
of a sensor fault, never depends on the other faults or on any sensor's own noise.

Actuator faults act on the effective deflection: the command ``c`` entering actuator ``i`` becomes
``k_i c + b_i``. Several faults on one actuator compose in the order given.

=========================  =====================================  ==================================
kind                       ``value``                              effect while active
=========================  =====================================  ==================================
``locked``                 lock position, or None (where it is)   k = 0, b = position
``hard_over``              position (e.g. a travel limit)         k = 0, b = position
``partial_loss``           fraction of the surface lost           k = 1 - fraction
``loss_of_effectiveness``  remaining effectiveness k              k
``wing_damage``            (lift-loss fraction, roll coefficient) plant parameters (see the plant)
``sensor_bias``            bias                                   y + bias
``sensor_drift``           drift rate (units/s)                   y + rate (t - onset)
``sensor_stuck``           None                                   y frozen at its onset reading
``sensor_dropout``         None                                   last reading before the onset
                                                                  held, flagged invalid
``sensor_noise``           extra noise standard deviation         y + std * N(0, 1) per sample
=========================  =====================================  ==================================

In a plant whose surface contributions are linear in deflection (the F-15 tables), a partial
loss of a fraction f is the loss of effectiveness k = 1 - f; both names are kept because they
are different faults on an aircraft with different causes.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["ACTUATOR_FAULTS", "SENSOR_FAULTS", "Fault", "FaultSchedule", "FaultState"]

ACTUATOR_FAULTS = ("locked", "hard_over", "partial_loss", "loss_of_effectiveness")
PLANT_FAULTS = ("wing_damage",)
SENSOR_FAULTS = ("sensor_bias", "sensor_drift", "sensor_stuck", "sensor_dropout", "sensor_noise")


@dataclass(frozen=True)
class Fault:
    """One scheduled fault.

    Parameters
    ----------
    kind : str
        One of :data:`ACTUATOR_FAULTS`, ``"wing_damage"`` or :data:`SENSOR_FAULTS`.
    target : str
        Actuator or sensor name (ignored for ``wing_damage``).
    onset : float or (float, float)
        Onset time; a pair (low, high) draws it uniformly from the fault's own stream.
    duration : float, optional
        The fault clears after this long; None keeps it to the end of the episode.
    value : float, tuple or None
        Magnitude, see the module table. ``partial_loss`` and ``loss_of_effectiveness`` take a
        value in [0, 1] (the fraction lost, the effectiveness kept); ``sensor_noise`` a
        standard deviation >= 0; ``wing_damage`` a pair; positions (``locked``,
        ``hard_over``) are in the actuator's unit and, where the plant declares its travel
        (:class:`FaultSchedule` ``actuator_limits``), must lie inside it.
    component : int, optional
        Sensor component affected (None: every component of the sensor).

    Raises
    ------
    ValueError, TypeError
        On an unknown kind, a missing or out-of-range value, or a bad onset or duration; the
        message names the field.
    """

    kind: str
    target: str = ""
    onset: float | tuple = 0.0
    duration: float | None = None
    value: float | tuple | None = None
    component: int | None = None

    def __post_init__(self):
        if not (isinstance(self.kind, str) and self.kind in _KINDS):
            raise ValueError(f"unknown fault kind {self.kind!r}; known: {list(_KINDS)}")
        if not isinstance(self.target, str):
            raise TypeError(f"fault target must be a name (str), got {self.target!r}")
        if self.component is not None and not (
            isinstance(self.component, int | np.integer) and self.component >= 0
        ):
            raise ValueError(
                f"fault component must be an index >= 0 or None, got {self.component!r}"
            )
        if (
            self.kind
            in (
                "hard_over",
                "partial_loss",
                "loss_of_effectiveness",
                "wing_damage",
                "sensor_bias",
                "sensor_drift",
                "sensor_noise",
            )
            and self.value is None
        ):
            raise ValueError(f"fault {self.kind!r} needs a value")
        if self.value is not None:
            _check_value(self.kind, self.value)
        if self.duration is not None and not (
            _is_number(self.duration) and np.isfinite(self.duration) and self.duration > 0
        ):
            raise ValueError(f"fault duration must be a number > 0 or None, got {self.duration!r}")
        onset = _numbers(self.onset, "fault onset")
        if onset.shape not in ((), (2,)):
            raise ValueError(
                f"fault onset must be a time or a pair (low, high), got {self.onset!r}"
            )
        low, high = np.broadcast_to(onset, (2,))
        if not (np.isfinite(low) and np.isfinite(high) and 0 <= low <= high):
            raise ValueError(f"onset must be a time >= 0 or a pair low <= high, got {self.onset}")

    @classmethod
    def coerce(cls, spec) -> "Fault":
        """A Fault from a Fault or a dict of its fields."""
        if isinstance(spec, Fault):
            return spec
        if not isinstance(spec, Mapping):
            raise TypeError(f"a fault must be a Fault or a dict of its fields, got {spec!r}")
        unknown = sorted(set(spec) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(
                f"unknown fault field(s) {unknown}; fields: {[f.name for f in fields(cls)]}"
            )
        return cls(**spec)


_KINDS = ACTUATOR_FAULTS + PLANT_FAULTS + SENSOR_FAULTS
_FRACTIONS = {
    "partial_loss": "the fraction of the surface lost",
    "loss_of_effectiveness": "the remaining effectiveness k",
}


def _is_number(value) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _numbers(value, name: str) -> np.ndarray:
    """``value`` as a float array; TypeError naming ``name`` if it is not numeric."""
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be numeric, got {value!r}")
    array = np.asarray(value)
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be numeric, got {value!r}")
    return array.astype(float)


def _check_value(kind: str, value) -> None:
    """ValueError / TypeError unless ``value`` suits a fault of ``kind`` (see the table)."""
    values = _numbers(value, f"{kind} value")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{kind} value must be finite, got {value!r}")
    if kind == "wing_damage":
        if values.shape != (2,):
            raise ValueError(
                f"wing_damage value must be a pair (lift-loss fraction, roll coefficient), "
                f"got {value!r}"
            )
        return
    if kind in ("sensor_bias", "sensor_drift"):
        return  # one value or one per component
    if values.ndim != 0:
        raise ValueError(f"{kind} value must be a number, got {value!r}")
    if kind in _FRACTIONS and not 0.0 <= float(values) <= 1.0:
        raise ValueError(f"{kind} value ({_FRACTIONS[kind]}) must lie in [0, 1], got {value!r}")
    if kind == "sensor_noise" and float(values) < 0.0:
        raise ValueError(f"sensor_noise value (a standard deviation) must be >= 0, got {value!r}")


@dataclass(frozen=True)
class FaultState:
    """True fault state at one time: effective-deflection parameters and plant damage."""

    k: np.ndarray
    b: np.ndarray
    wing_damage: tuple
    active: tuple
    onset: tuple


@dataclass
class _Runtime:
    onset: float
    end: float
    rng: np.random.Generator
    latched: np.ndarray | None = None
    held_noise: np.ndarray | None = field(default=None)


class FaultSchedule:
    """The faults of one episode, with their onsets and random streams.

    Parameters
    ----------
    faults : sequence of Fault or dict
    actuators : sequence of str
        Actuator names, in the order of the plant's k and b vectors.
    sensors : mapping of str to slice, optional
        Where each sensor's components sit in the measurement vector.
    actuator_limits : mapping of str to (low, high), optional
        Travel of the actuators: a ``locked`` or ``hard_over`` position outside it raises
        ValueError (the plant would clamp it silently to the limit).
    unit : str
        Unit of the positions and limits, for the error messages ("rad" also shows degrees).
    """

    def __init__(
        self,
        faults: Sequence = (),
        actuators: Sequence[str] = (),
        sensors: Mapping[str, slice] | None = None,
        actuator_limits: Mapping[str, tuple[float, float]] | None = None,
        unit: str = "",
    ):
        if isinstance(faults, Mapping | Fault | str):
            raise TypeError(f"faults must be a sequence of Fault or dict, got {faults!r}")
        self.faults = tuple(Fault.coerce(f) for f in faults)
        self.actuators = tuple(actuators)
        self.sensors = dict(sensors or {})
        limits = dict(actuator_limits or {})
        for fault in self.faults:
            if fault.kind in ACTUATOR_FAULTS and fault.target not in self.actuators:
                raise ValueError(f"unknown actuator {fault.target!r}; have {self.actuators}")
            if fault.kind in SENSOR_FAULTS and fault.target not in self.sensors:
                raise ValueError(f"unknown sensor {fault.target!r}; have {tuple(self.sensors)}")
            positioned = fault.kind in ("locked", "hard_over") and fault.value is not None
            if positioned and fault.target in limits:
                _check_position(fault, limits[fault.target], unit)
        self._runtime = None

    def reset(self, seed_sequence: np.random.SeedSequence):
        """Draw the onsets, one stream per fault, and clear every latched value."""
        self._runtime = []
        for fault, child in zip(self.faults, seed_sequence.spawn(len(self.faults)), strict=True):
            rng = np.random.default_rng(child)
            low, high = np.broadcast_to(np.asarray(fault.onset, dtype=float), (2,))
            onset = float(rng.uniform(low, high)) if high > low else float(low)
            end = np.inf if fault.duration is None else onset + fault.duration
            self._runtime.append(_Runtime(onset=onset, end=end, rng=rng))

    def _require_reset(self):
        if self._runtime is None:
            raise RuntimeError("FaultSchedule used before reset")

    @property
    def onsets(self) -> np.ndarray:
        """Onset time of every fault (after reset)."""
        self._require_reset()
        return np.array([r.onset for r in self._runtime])

    def active(self, t: float) -> np.ndarray:
        """Which faults are active at time t."""
        self._require_reset()
        return np.array([r.onset <= t + 1e-12 < r.end for r in self._runtime], dtype=bool)

    def next_event(self, t: float) -> float:
        """Earliest onset or clearance strictly after t (inf if none)."""
        self._require_reset()
        times = [s for r in self._runtime for s in (r.onset, r.end) if s > t + 1e-12]
        return min(times, default=np.inf)

    def state(self, t: float, positions=None) -> FaultState:
        """Fault state at time t.

        Parameters
        ----------
        t : float
        positions : array_like, optional
            Current actuator positions; a ``locked`` fault without a value locks where its
            actuator is at the first call at or after its onset.
        """
        active = self.active(t)
        k = np.ones(len(self.actuators))
        b = np.zeros(len(self.actuators))
        wing = (0.0, 0.0)
        for fault, runtime, on in zip(self.faults, self._runtime, active, strict=True):
            if on and fault.kind == "wing_damage":
                wing = tuple(float(v) for v in fault.value)
            if fault.kind not in ACTUATOR_FAULTS:
                continue
            if not on:
                runtime.latched = None
                continue
            i = self.actuators.index(fault.target)
            if fault.kind in ("locked", "hard_over"):
                if runtime.latched is None:
                    position = fault.value
                    if position is None:
                        if positions is None:
                            raise ValueError("a locked fault without value needs positions")
                        position = positions[i]
                    runtime.latched = np.array(float(position))
                fault_k, fault_b = 0.0, float(runtime.latched)
            elif fault.kind == "partial_loss":
                fault_k, fault_b = 1.0 - float(fault.value), 0.0
            else:
                fault_k, fault_b = float(fault.value), 0.0
            k[i], b[i] = fault_k * k[i], fault_k * b[i] + fault_b
        return FaultState(
            k=k,
            b=b,
            wing_damage=wing,
            active=tuple(bool(a) for a in active),
            onset=tuple(r.onset for r in self._runtime),
        )

    def corrupt(self, y, fresh, t: float):
        """Apply the active sensor faults to one measurement vector.

        Parameters
        ----------
        y : ndarray
            Measurement vector (not modified).
        fresh : ndarray of bool
            Per sensor (in the order of ``sensors``), whether it produced a new sample now.
        t : float

        Returns
        -------
        y : ndarray
            Corrupted copy.
        fresh, valid : ndarray of bool
            Per sensor: a dropped-out sensor is neither fresh nor valid.
        """
        y = np.array(y, dtype=float)
        fresh = np.array(fresh, dtype=bool)
        valid = np.ones(len(self.sensors), dtype=bool)
        names = list(self.sensors)
        active = self.active(t)
        for fault, runtime, on in zip(self.faults, self._runtime, active, strict=True):
            if fault.kind not in SENSOR_FAULTS:
                continue
            idx = np.arange(len(y))[self.sensors[fault.target]]
            if fault.component is not None:
                idx = idx[[fault.component]]
            if not on:
                # A dropout holds the last reading before its onset; a stuck sensor its first.
                runtime.latched = y[idx].copy() if fault.kind == "sensor_dropout" else None
                continue
            j = names.index(fault.target)
            if fault.kind == "sensor_bias":
                y[idx] += fault.value
            elif fault.kind == "sensor_drift":
                y[idx] += fault.value * (t - runtime.onset)
            elif fault.kind == "sensor_noise":
                if fresh[j] or runtime.held_noise is None:
                    runtime.held_noise = fault.value * runtime.rng.standard_normal(len(idx))
                y[idx] += runtime.held_noise
            else:  # stuck or dropout
                if runtime.latched is None:
                    runtime.latched = y[idx].copy()
                y[idx] = runtime.latched
                if fault.kind == "sensor_dropout":
                    fresh[j] = False
                    valid[j] = False
        return y, fresh, valid

    def describe(self, t: float) -> tuple:
        """Per fault: kind, target, onset, end and whether it is active at t (for ``info``)."""
        active = self.active(t)
        return tuple(
            {
                "kind": f.kind,
                "target": f.target,
                "onset": r.onset,
                "end": r.end,
                "active": bool(a),
            }
            for f, r, a in zip(self.faults, self._runtime, active, strict=True)
        )


def _check_position(fault: Fault, limits: tuple[float, float], unit: str) -> None:
    """ValueError unless a locked / hard-over position lies inside the actuator's travel."""
    low, high = (float(v) for v in limits)
    position = float(fault.value)
    if low <= position <= high:
        return
    travel = f"[{low:.4g}, {high:.4g}] {unit}".rstrip()
    if unit == "rad":
        travel += f" ({np.degrees(low):.1f} to {np.degrees(high):.1f} deg)"
    raise ValueError(
        f"{fault.kind} value {fault.value!r} {unit} for {fault.target!r} is outside its travel "
        f"{travel}; positions are in {unit or 'the actuator unit'}, and the plant would clamp "
        "it to the limit".replace("  ", " ")
    )
