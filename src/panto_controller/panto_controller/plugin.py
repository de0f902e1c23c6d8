"""Bring your own controller: the plug-in interface of the controller stage (no rclpy).

A controller is a class built once per run from a :class:`ControllerContext`, with ``reset()``
and ``command(observation) -> float`` called at every control instant k:

    class MyController:
        def __init__(self, context):             # ControllerContext: dt, model, k_bar, fit, speed, ...
            self.c = 400.0
        def reset(self):                         # called once before the first instant
            pass
        def command(self, observation):          # Observation at t_k; returns u_k in N (> 0 upward)
            return -self.c * observation.state[1]

Optional class attributes: ``passive_force_N`` (the force applied when a command is refused;
default 0 N), ``uses_measurements`` (True: in the node graph the controller node waits for
``sensors/displacement`` stamped t_k, and ``observation.measurement`` is y_k, offline and in the
graph alike; default False: None in both), ``supports_thresholds`` (True: the controller applies
Eq. 25 from ``context.thresholds_N`` itself; default False: threshold=on is refused).

Loaded by :func:`load_controller_class` from a spec: a built-in name (:data:`BUILTINS`, see
``panto_controller.baselines``), ``package.module:Class``, ``path/to/file.py:Class``, or the name
of an entry point of the group ``panto.controllers`` of an installed package.

:class:`ControllerHost` runs a controller for the offline loop and for the controller node alike:
a command that raises, is not a real scalar or is not finite is refused at that instant (counted,
the passive force applied instead, the first refusal logged in one line), never a crash.
"""
import dataclasses
import importlib
import importlib.metadata
import importlib.util
import math
import numbers
import pathlib
import sys
import typing

import numpy as np

from panto_controller.baselines import BUILTINS, HinfController
from panto_msgs_py.errors import PantoInputError

ENTRY_POINT_GROUP = 'panto.controllers'
DEFAULT_CONTROLLER = 'hinf'


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerContext:
    """What a controller is built from: the run's timing, models and design data."""

    dt_s: float                          # plant step
    control_dt_s: float                  # control period (dt * control_period_steps)
    pantograph: typing.Any               # PantographParameters the estimator and the design believe in
    design_model: typing.Any             # panto_controller.design.DesignModel: Eq. (11) at k_bar, dx_max
                                         # (None in a node given gain_file without k_bar)
    catenary_stiffness_N_per_m: float    # k_bar (nan when not given)
    stiffness_fit: typing.Any            # StiffnessFit of Eq. (9) (k(s) along the line), None when unknown
    speed_kmh: float
    start_position_m: float              # position of the collector along the line at t = 0 (nan if unknown)
    span_m: float                        # span length (nan if unknown)
    seed: int
    settings: typing.Any                 # ControllerSettings (u_max, dx_max, rho, washout cutoffs)
    uplift_force_N: float                # static uplift F_l on the last mass
    gain: typing.Any = None              # the stock H-infinity Gain (synthesised, gain_file or gain_K)
    thresholds_N: typing.Optional[tuple] = None   # Eq. (25) (u_s, u_h, u_l) when threshold is on

    @property
    def speed_m_per_s(self):
        return self.speed_kmh / 3.6


class Observation(typing.NamedTuple):
    """What a controller sees at control instant k (all read-only)."""

    time_s: float                        # t_k
    position_m: float                    # collector position along the line: start + v t_k
    state: np.ndarray                    # x_hat_k = [x1, x1', ..., xn, xn'] (m, m/s) from the estimator
    measurement: typing.Optional[np.ndarray]   # y_k, raw displacements (m); None unless uses_measurements
    contact_force_N: float               # the estimator's contact force F_l + k_bar x1 + d (Eq. 11 + disturbance state)
    step: int                            # k


def _frozen(array):
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def observation(t_ns, start_position_m, speed_m_per_s, estimate, measurement, contact_force_N, step):
    """The :class:`Observation` of instant ``step`` stamped ``t_ns`` (one formula for the node and offline)."""
    time_s = t_ns * 1e-9
    return Observation(time_s=time_s, position_m=start_position_m + speed_m_per_s * time_s, state=_frozen(estimate),
                       measurement=None if measurement is None else _frozen(measurement),
                       contact_force_N=float(contact_force_N), step=int(step))


def _spec_error(spec, detail):
    return PantoInputError(f'controller={spec!r}: {detail}; give a built-in ({", ".join(BUILTINS)}), '
                           f'module:Class, path/to/file.py:Class or an installed {ENTRY_POINT_GROUP} entry point')


def _class_from_file(spec, path_text, name):
    path = pathlib.Path(path_text)
    if not path.is_file():
        raise _spec_error(spec, f'no file {path_text}')
    module_name = f'panto_controller_plugin_{abs(hash(str(path.resolve())))}'
    module = sys.modules.get(module_name)
    if module is None:
        module_spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(module_spec)
        try:
            module_spec.loader.exec_module(module)
        except Exception as error:       # noqa: BLE001  the user's file: one line, not a traceback
            raise _spec_error(spec, f'importing {path_text} failed: {type(error).__name__}: {error}') from None
        sys.modules[module_name] = module
    return _attribute(spec, module, name)


def _attribute(spec, module, name):
    value = module
    for part in name.split('.'):
        value = getattr(value, part, None)
        if value is None:
            raise _spec_error(spec, f'{getattr(module, "__name__", module)} has no {name!r}')
    return value


def load_controller_class(spec, entry_points=None):
    """The controller class of ``spec`` (see the module notes), or a one-line :class:`PantoInputError`.

    ``entry_points``: the ``importlib.metadata.EntryPoint`` objects to search (default: the
    installed ones of the group ``panto.controllers``).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise _spec_error(spec, 'must be a non-empty string')
    if spec in BUILTINS:
        cls = BUILTINS[spec]
    elif ':' in spec:
        module_text, _, name = spec.rpartition(':')
        if not module_text or not name:
            raise _spec_error(spec, 'needs MODULE:Class or FILE.py:Class')
        if module_text.endswith('.py'):
            cls = _class_from_file(spec, module_text, name)
        else:
            try:
                module = importlib.import_module(module_text)
            except Exception as error:   # noqa: BLE001
                raise _spec_error(spec, f'importing {module_text} failed: {type(error).__name__}: {error}') from None
            cls = _attribute(spec, module, name)
    else:
        found = entry_points if entry_points is not None else importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
        matches = [ep for ep in found if ep.name == spec and getattr(ep, 'group', ENTRY_POINT_GROUP) == ENTRY_POINT_GROUP]
        if not matches:
            raise _spec_error(spec, 'unknown')
        try:
            cls = matches[0].load()
        except Exception as error:       # noqa: BLE001
            raise _spec_error(spec, f'loading entry point {matches[0].value} failed: {type(error).__name__}: {error}') \
                from None
    if not isinstance(cls, type) or not callable(getattr(cls, 'command', None)) \
            or not callable(getattr(cls, 'reset', None)):
        raise _spec_error(spec, 'is not a class with reset() and command(observation)')
    return cls


def _as_force(value):
    """u as a float, or None when it is not a finite real scalar (a bool, a vector, NaN, inf)."""
    if type(value) is float:              # what the built-in controllers return: the one check it needs
        return value if math.isfinite(value) else None
    if isinstance(value, bool) or isinstance(value, np.bool_):
        return None
    if isinstance(value, np.ndarray):
        if value.shape != ():
            return None
        value = value[()]
    if not isinstance(value, numbers.Real):
        return None
    force = float(value)
    return force if math.isfinite(force) else None


class ControllerHost:
    """Builds a controller from its spec and context and runs it, refusing bad commands.

    ``log(text)`` receives one line at the first refusal; ``refusals`` counts them all.
    """

    def __init__(self, spec, context, log=None, entry_points=None):
        self.spec = spec
        cls = load_controller_class(spec, entry_points)
        if context.thresholds_N is not None and not getattr(cls, 'supports_thresholds', False):
            raise PantoInputError(f'controller={spec!r} does not apply Eq. (25): threshold=on needs a controller with '
                                  'supports_thresholds (hinf, hinf-paper, lqr, scheduled)')
        try:
            self.controller = cls(context)
            self.controller.reset()
        except PantoInputError:
            raise
        except Exception as error:      # noqa: BLE001  the user's constructor: one line
            raise PantoInputError(f'controller={spec!r}: building it failed: {type(error).__name__}: {error}') from None
        passive = getattr(self.controller, 'passive_force_N', 0.0)
        self.passive_force_N = _as_force(passive) if _as_force(passive) is not None else 0.0
        self.uses_measurements = bool(getattr(self.controller, 'uses_measurements', False))
        self.log = log
        self.refusals = 0
        self.first_refusal = None

    @property
    def is_stock(self):
        """The stock H-infinity law (the node publishes its gain)."""
        return isinstance(self.controller, HinfController)

    def command(self, observation):
        """u_k of the controller, or the passive force when it raises or returns no finite scalar."""
        try:
            value = self.controller.command(observation)
            force = _as_force(value)
            reason = None if force is not None else f'returned {type(value).__name__} {value!r:.60}, ' \
                                                    'not a finite scalar'
        except Exception as error:       # noqa: BLE001  refused at this instant, never a crash of the loop
            force, reason = None, f'raised {type(error).__name__}: {error}'
        if force is not None:
            return force
        self.refusals += 1
        if self.first_refusal is None:
            self.first_refusal = (f'controller {self.spec!r} {reason} at t = {observation.time_s:.6f} s: passive '
                                  f'force {self.passive_force_N:g} N applied (counted as controller_refusals)')
            if self.log is not None:
                self.log(self.first_refusal)
        return self.passive_force_N
