"""Noisy displacement sensors on the pantograph masses (Zhang et al. 2019, Sec. III-B and IV-A).

The paper assumes that the vertical displacement of every mass is measured and that the
measurement noise is zero-mean Gaussian white noise with covariance R = diag(1e-4, 1e-4, 1e-4) m^2,
i.e. a standard deviation of 0.01 m per channel (Sec. IV-A). :class:`DisplacementSensors` adds
that noise to the true displacements. The random generator is passed in (one ``seed`` split with
``np.random.SeedSequence(seed).spawn(n)`` upstream), so a run is deterministic.

The sensor holds no time state: ``measure`` draws one sample per call from the generator it was
given, and the generator's state is the only thing that advances.

:class:`SensorSettings` is the one definition of the sensors' settings (the ``sensors`` node's
parameters and the offline loop's); :class:`SensorStage` is what both run at a control instant.
"""
import dataclasses
import math

import numpy as np

from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.link_faults import DISPLACEMENT_LINK, link_channel
from panto_msgs_py.param_check import check_fields
from panto_msgs_py.param_schema import param_field
from panto_sim.faults import SensorFaults

#: Standard deviation of each displacement channel in m (Sec. IV-A: R = 1e-4 m^2).
DEFAULT_NOISE_STD_M = 0.01


class DisplacementSensors:
    """Gaussian displacement sensors, one channel per pantograph mass.

    Parameters
    ----------
    noise_std_m : float or sequence of float
        Standard deviation of each channel in m, >= 0 (0 gives exact measurements). A scalar
        applies to every channel and accepts any channel count; a sequence fixes the count.
    rng : numpy.random.Generator
        The seeded generator that draws the noise.

    """

    def __init__(self, noise_std_m=DEFAULT_NOISE_STD_M, rng=None):
        if not isinstance(rng, np.random.Generator):
            raise PantoInputError(
                f'sensors.rng={type(rng).__name__} must be a numpy.random.Generator (np.random.default_rng(seed))')
        values = np.atleast_1d(np.asarray(noise_std_m, dtype=object))
        if values.ndim != 1 or values.size == 0:
            raise PantoInputError(f'sensors.noise_std_m={noise_std_m!r} must be a number or a non-empty list of numbers')
        stds = [require_range(f'sensors.noise_std_m[{i}]', value, 0.0, 1.0, unit='m') for i, value in enumerate(values)]
        self._scalar = np.ndim(noise_std_m) == 0
        self._noise_std_m = np.array(stds)
        # one sigma for every channel (the usual case): the noise is rng.normal(0, sigma, n), the same
        # draws as sigma * rng.standard_normal(n) in one call (Generator.normal is 0 + sigma * z per sample)
        self._uniform_std = stds[0] if all(std == stds[0] for std in stds) else None
        self._rng = rng
        self._std_by_count = {}          # channel count -> the sigma of each channel (measure's hot path)
        self._prepared = None            # the noise of the next measure(), drawn ahead by prepare()

    @property
    def noise_std_m(self):
        """Standard deviation per channel in m (a copy)."""
        return self._noise_std_m.copy()

    def covariance(self, channel_count=None):
        """Measurement covariance R = diag(sigma^2) in m^2 for the filter (Eq. 13, R_k)."""
        count = self._channel_count(channel_count)
        return np.diag(np.broadcast_to(self._noise_std_m ** 2, (count,)).copy())

    def _channel_count(self, count):
        if count is None:
            return self._noise_std_m.size
        if not self._scalar and count != self._noise_std_m.size:
            raise PantoInputError(
                f'sensors: {count} displacements given, noise_std_m has {self._noise_std_m.size} channels; they must match')
        return count

    def measure(self, true_displacements_m):
        """Return y = x + v, v ~ N(0, diag(sigma^2)), for the true mass displacements in m."""
        true = np.asarray(true_displacements_m, dtype=float)
        if true.ndim != 1 or true.size == 0:
            raise PantoInputError(
                f'sensors.measure: true_displacements_m must be a 1-D array of mass displacements, got shape {true.shape}')
        if not all(map(math.isfinite, true.tolist())):      # a few floats: cheaper than np.isfinite(...).all()
            raise PantoInputError('sensors.measure: true_displacements_m must be finite numbers')
        noise = self._prepared
        if noise is None:
            noise = self._noise(true.size)
        elif noise.size != true.size:
            raise PantoInputError(f'sensors.measure: {true.size} displacements given, the prepared noise has '
                                  f'{noise.size} channels')
        self._prepared = None
        return true + noise

    def prepare(self, channel_count):
        """Draw the noise of the next :meth:`measure` now (a node does it while it waits for the state).

        The generator yields the same numbers in the same order, so the measurements are unchanged.
        """
        if self._prepared is None:
            self._prepared = self._noise(self._channel_count(channel_count))

    def _noise(self, count):
        """v ~ N(0, diag(sigma^2)) for ``count`` channels: one draw per channel, in channel order."""
        if self._uniform_std is not None and (self._scalar or count == self._noise_std_m.size):
            return self._rng.normal(0.0, self._uniform_std, count)
        return self._std(count) * self._rng.standard_normal(count)

    def _std(self, count):
        std = self._std_by_count.get(count)
        if std is None:
            count = self._channel_count(count)
            std = self._std_by_count[count] = np.broadcast_to(self._noise_std_m, (count,))
        return std


@dataclasses.dataclass(frozen=True)
class SensorSettings:
    """Settings of the displacement sensors; fields = the sensors node's parameters."""

    sensor_noise_std: float = param_field(DEFAULT_NOISE_STD_M, 'standard deviation of each displacement sensor '
                                          '(Sec. IV-A: R = sigma^2)', 'm', 0.0, 1.0, read_only=True)

    def __post_init__(self):
        check_fields(self)


def sensor_rng(seed):
    """The sensor noise generator of a run: first child of SeedSequence(seed) (one child per consumer)."""
    return np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(1)[0])


class SensorStage:
    """y_k = x_k + v_k on every mass at a control instant, from the run's seeded generator."""

    def __init__(self, settings, mass_count, seed, faults=None, control_dt_s=1e-3):
        self.sensors = DisplacementSensors(settings.sensor_noise_std, rng=sensor_rng(seed))
        self.mass_count = mass_count
        # faults (panto_msgs_py.fault_spec.FaultSpec): the sensors' own, then the displacement link
        # (applied here, by the sending stage, so the graph and the offline loop see the same samples)
        self.faults = SensorFaults(faults, seed, control_dt_s) if faults is not None and faults.sensors else None
        self.link = link_channel(faults, DISPLACEMENT_LINK, seed, control_dt_s)

    def measure(self, true_displacements_m):
        y = self.sensors.measure(true_displacements_m)
        if self.faults is not None:
            y = self.faults.apply(y)
        if self.link is not None:
            y = self.link.transmit(y)
        return y

    def prepare(self):
        """Draw the next measurement's noise ahead (the sensors node does it between states); same numbers."""
        self.sensors.prepare(self.mass_count)
