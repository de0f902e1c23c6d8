"""The control-oriented model of Eq. (11) and the gain file (Zhang et al. 2019, Sec. III-A, III-C).

Notation (paper -> code), state x = [x1, x1', x2, x2', ..., xn, xn'] (n = 3 for the DSA380)
----------------------------------------------------------------------------------------------
* ``A``    Eq. (11) with the catenary spring k_bar on the collector: A[1, 0] = -(k1 + k_bar)/m1.
* ``B1``   disturbance w (N, a force on the collector, positive downward like the contact force):
           [0, -1/m1, 0, ...]^T.
* ``B2``   control force u (N, positive = upward on the last mass): [0, ..., 0, 1/mn]^T.
* ``C1``, ``D11``  z1 = x1'' = C1 x + D11 w, i.e. row 2 of A and D11 = -1/m1 (printed "B11").
* ``C2``, ``D22``  z2 = u: C2 = 0, D22 = 1 (printed "B22 = 1").
* ``C3``   z3 = (x2 - x1)/dx_max: [-1/dx_max, 0, 1/dx_max, 0, ...] so that |z3| <= 1 is Eq. (8).
* ``D12`` = ``B12`` = 0: the acceleration does not feed through u (u acts on the last mass).

Which catenary stiffness goes into A
------------------------------------
Eq. (11) prints k(1) in A and C1. Read literally that is Eq. (9) at t = 1 s, i.e. the stiffness
at v*1 s along the line: 100 m at 360 km/h, 4 m past a support of the 48 m span, near the
stiffest point. That value depends on the speed and on where the line starts, so it cannot be
what a line-and-speed-independent model means; we take it for a typo. The linear time-invariant
model should carry the restoring stiffness the collector sees on average, so the default is the
span mean of the fit, (1/L) int_0^L k(s) ds = sum_i a_i c_i sqrt(pi)/L (``StiffnessFit.mean_stiffness``).
A plain number may be passed instead.

Gain file
---------
:func:`write_gain_yaml` stores a design as ``config/gains/NAME.yaml``; :func:`load_gain_yaml` reads
it back with strict keys. The convention stored with it: u = K (x_hat - x_op), u > 0 upward on
the last mass, in N; the controller node applies it through ``actuation.StateFeedbackActuation``.
"""
import dataclasses
import datetime
import pathlib

import numpy as np
import yaml

from panto_msgs_py.config import load_yaml_mapping, reject_unknown_keys
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.output_files import atomic_output
from panto_msgs_py.strict_yaml import refuse_bool

#: Default bound of |x2 - x1| about its static value (m). Eq. (8) asks to keep it "within the range
#: of uncontrolled": on the span-periodic surrogate (1500-4000 N/m, 360 km/h) the uncontrolled
#: x2 - x1 swings 0.019 m peak to peak, +/-0.0096 m about its static value. The feedback acts on
#: deviations (washout in actuation.py), so the bound is the amplitude, 0.01 m.
DEFAULT_DX_MAX_M = 0.01


@dataclasses.dataclass(frozen=True, eq=False)
class DesignModel:
    """Eq. (11) for one pantograph and catenary stiffness (matrices read-only)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    C2: np.ndarray
    D22: np.ndarray
    C3: np.ndarray
    catenary_stiffness_N_per_m: float
    dx_max_m: float
    pantograph_name: str = ''
    state_names: tuple = ()

    def __post_init__(self):
        for field in ('A', 'B1', 'B2', 'C1', 'D11', 'D12', 'C2', 'D22', 'C3'):
            matrix = np.array(getattr(self, field), dtype=float)
            matrix.setflags(write=False)
            object.__setattr__(self, field, matrix)

    @property
    def state_size(self):
        return self.A.shape[0]


def build_design_model(pantograph, catenary_stiffness, dx_max_m=DEFAULT_DX_MAX_M):
    """Eq. (11) for ``pantograph`` (>= 2 masses) on a catenary spring.

    Parameters
    ----------
    pantograph : PantographParameters
        The shared description (``load_pantograph('dsa380')``).
    catenary_stiffness : float or StiffnessFit
        k_bar in N/m, or a fit whose span mean is used (see the module notes on k(1)).
    dx_max_m : float
        Bound of |x2 - x1| in m, > 0 (C3 of Eq. 11).

    """
    k_bar = getattr(catenary_stiffness, 'mean_stiffness', catenary_stiffness)
    k_bar = require_range('design.catenary_stiffness', k_bar, 0.0, 1e6, low_open=True, unit='N/m')
    dx_max = require_range('design.dx_max', dx_max_m, 0.0, 1.0, low_open=True, unit='m')
    n = pantograph.mass_count
    if n < 2:
        raise PantoInputError(f'pantograph {pantograph.name}: the displacement constraint x2 - x1 needs >= 2 masses, it has {n}')
    A, B1, B2 = pantograph.state_space(k_bar)
    size = 2 * n
    C1 = A[1:2, :].copy()                 # x1'' = row 2 of A ...
    D11 = B1[1:2, :].copy()               # ... + (-1/m1) w
    C3 = np.zeros((1, size))
    C3[0, 0] = -1.0 / dx_max
    C3[0, 2] = 1.0 / dx_max
    names = []
    for i in range(n):
        names += [f'x{i + 1}', f'x{i + 1}_dot']
    return DesignModel(A=A, B1=B1, B2=B2, C1=C1, D11=D11, D12=np.zeros((1, 1)), C2=np.zeros((1, size)),
                       D22=np.ones((1, 1)), C3=C3, catenary_stiffness_N_per_m=k_bar, dx_max_m=dx_max,
                       pantograph_name=pantograph.name, state_names=tuple(names))


# ---------------------------------------------------------------------------------------- gain file
_GAIN_KEYS = {'pantograph', 'state', 'convention', 'K', 'gamma', 'u_max_N', 'dx_max_m', 'rho_N2s',
              'catenary_stiffness_N_per_m', 'closed_loop_poles', 'solver', 'status', 'meta'}
GAIN_CONVENTION = 'u = K (x_hat - x_op); u > 0 is an upward force on the last mass, N; x in m and m/s'


@dataclasses.dataclass(frozen=True)
class GainFile:
    """A state-feedback gain as stored by :func:`write_gain_yaml`."""

    K: tuple
    gamma: float
    u_max_N: float
    dx_max_m: float
    rho_N2s: float
    catenary_stiffness_N_per_m: float
    pantograph: str
    state: tuple
    closed_loop_poles: tuple
    solver: str
    status: str
    meta: dict


def write_gain_yaml(path, design, meta=None, *, overwrite=True):
    """Write a :class:`~panto_controller.hinf_lmi.HinfDesign` to ``path``; returns the path.

    Written to ``NAME.partial.yaml`` and renamed on success (:func:`~panto_msgs_py.output_files.atomic_output`);
    ``overwrite=False`` refuses an existing file.
    """
    for name in ('K', 'gamma', 'u_max_N', 'dx_max_m', 'rho_N2s', 'model', 'poles', 'solver', 'status'):
        if not hasattr(design, name):
            raise PantoInputError(f'write_gain_yaml: design must be an HinfDesign (missing {name!r})')
    meta = dict(meta or {})
    meta.setdefault('written_utc', datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ'))
    model = design.model
    data = {
        'pantograph': model.pantograph_name,
        'state': list(model.state_names),
        'convention': GAIN_CONVENTION,
        'K': [float(v) for v in np.ravel(design.K)],
        'gamma': float(design.gamma),
        'u_max_N': float(design.u_max_N),
        'dx_max_m': float(design.dx_max_m),
        'rho_N2s': float(design.rho_N2s),
        'catenary_stiffness_N_per_m': float(model.catenary_stiffness_N_per_m),
        'closed_loop_poles': [[float(p.real), float(p.imag)] for p in design.poles],
        'solver': str(design.solver),
        'status': str(design.status),
        'meta': meta,
    }
    path = pathlib.Path(path)
    with atomic_output(path, overwrite=overwrite, what='gain file') as temporary:
        with open(temporary, 'w', encoding='utf-8') as stream:
            stream.write('# Multi-objective H-infinity state-feedback gain, Zhang et al. 2019, Eqs. 11-12 and 21-23.\n'
                         '# Written by panto_controller.design.write_gain_yaml; closed_loop_poles are [real, imag] in rad/s.\n')
            yaml.safe_dump(data, stream, sort_keys=False, default_flow_style=None)
    return path


def _stored_number(path, key, value):
    """A number of the gain file (inf/nan allowed: an infeasible design stores gamma = inf), never a bool."""
    refuse_bool(f'{path}: {key}', value)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise PantoInputError(f'{path}: {key}={value!r} is not a number') from None


def load_gain_yaml(path):
    """Read a gain file written by :func:`write_gain_yaml`; returns a :class:`GainFile`."""
    data = load_yaml_mapping(path)
    reject_unknown_keys(str(path), data, _GAIN_KEYS)
    for key in ('K', 'u_max_N'):
        if key not in data:
            raise PantoInputError(f'{path}: missing key {key!r}')
    gains = data['K']
    if not isinstance(gains, list) or not gains or len(gains) % 2:
        raise PantoInputError(f'{path}: K must be a list of 2n numbers (n masses: [x1, x1_dot, ...])')
    K = tuple(require_range(f'{path}: K[{i}]', refuse_bool(f'{path}: K[{i}]', value)) for i, value in enumerate(gains))
    state = tuple(str(s) for s in data.get('state', ()))
    if state and len(state) != len(K):
        raise PantoInputError(f'{path}: state has {len(state)} names, K has {len(K)} entries; they must match')
    poles = data.get('closed_loop_poles') or ()
    if not isinstance(poles, list) or not all(isinstance(pair, list) and len(pair) == 2 for pair in poles):
        raise PantoInputError(f'{path}: closed_loop_poles must be a list of [real, imag] pairs')
    poles = tuple(complex(_stored_number(path, f'closed_loop_poles[{i}][0]', pair[0]),
                          _stored_number(path, f'closed_loop_poles[{i}][1]', pair[1])) for i, pair in enumerate(poles))
    meta = data.get('meta') or {}
    if not isinstance(meta, dict):
        raise PantoInputError(f'{path}: meta must be a mapping')
    return GainFile(
        K=K, gamma=_stored_number(path, 'gamma', data.get('gamma', float('nan'))),
        u_max_N=require_range(f'{path}: u_max_N', refuse_bool(f'{path}: u_max_N', data['u_max_N']), 0.0, low_open=True,
                              unit='N'),
        dx_max_m=_stored_number(path, 'dx_max_m', data.get('dx_max_m', float('nan'))),
        rho_N2s=_stored_number(path, 'rho_N2s', data.get('rho_N2s', float('nan'))),
        catenary_stiffness_N_per_m=_stored_number(path, 'catenary_stiffness_N_per_m',
                                                  data.get('catenary_stiffness_N_per_m', float('nan'))),
        pantograph=str(data.get('pantograph', '')), state=state, closed_loop_poles=poles,
        solver=str(data.get('solver', '')), status=str(data.get('status', '')), meta=meta)
