"""The pantograph description shared by the plant, the estimator and the controller.

A pantograph is a chain of lumped masses (Zhang et al. 2019, Eq. 1-2): mass 1 is the collector in
contact with the wire, the last mass carries the static uplift F_l and the control force u.
``stiffnesses[i]``/``dampings[i]`` join mass i to mass i+1; the last entry joins the last mass to
the car roof. The DSA380 of Table 1 has three masses, the EN 50318 reference pantograph two.

Notation: M_p, C_p, K_p of Eq. (2); the state x = [x1, x1', x2, x2', ..., xn, xn'] of Eq. (11).
"""
import dataclasses

import numpy as np

from panto_msgs_py.config import load_yaml_mapping, reject_unknown_keys, resolve_named_file
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.output_files import safe_file_stem
from panto_msgs_py.strict_yaml import refuse_bool


def _number(name, value, *bounds, **options):
    """``require_range`` that also refuses a boolean: YAML ``true`` is not the number 1."""
    return require_range(name, refuse_bool(name, value), *bounds, **options)


@dataclasses.dataclass(frozen=True)
class PantographParameters:
    """Lumped-mass pantograph (SI units); immutable, validated on construction."""

    name: str
    masses_kg: tuple
    stiffnesses_N_per_m: tuple
    dampings_Ns_per_m: tuple
    uplift_static_N: float
    uplift_aero_coefficient_N_per_kmh2: float = 0.0
    description: str = ''

    def __post_init__(self):
        n = len(self.masses_kg)
        if n < 1:
            raise PantoInputError(f'pantograph {self.name}: masses_kg must list at least one mass')
        for field_name in ('stiffnesses_N_per_m', 'dampings_Ns_per_m'):
            if len(getattr(self, field_name)) != n:
                raise PantoInputError(
                    f'pantograph {self.name}: {field_name} has {len(getattr(self, field_name))} entries, '
                    f'masses_kg has {n}; they must match')
        masses = tuple(_number(f'pantograph {self.name}: masses_kg[{i}]', m, 0.0, low_open=True, unit='kg')
                       for i, m in enumerate(self.masses_kg))
        stiff = tuple(_number(f'pantograph {self.name}: stiffnesses_N_per_m[{i}]', k, 0.0, unit='N/m')
                      for i, k in enumerate(self.stiffnesses_N_per_m))
        damp = tuple(_number(f'pantograph {self.name}: dampings_Ns_per_m[{i}]', c, 0.0, unit='Ns/m')
                     for i, c in enumerate(self.dampings_Ns_per_m))
        for i in range(n - 1):
            if stiff[i] == 0.0:
                raise PantoInputError(
                    f'pantograph {self.name}: stiffnesses_N_per_m[{i}]=0 leaves mass {i + 1} unconnected; it must be > 0')
        object.__setattr__(self, 'masses_kg', masses)
        object.__setattr__(self, 'stiffnesses_N_per_m', stiff)
        object.__setattr__(self, 'dampings_Ns_per_m', damp)
        object.__setattr__(self, 'uplift_static_N',
                           _number(f'pantograph {self.name}: uplift.static_N', self.uplift_static_N, 0.0, unit='N'))
        object.__setattr__(self, 'uplift_aero_coefficient_N_per_kmh2',
                           _number(f'pantograph {self.name}: uplift.aero_coefficient_N_per_kmh2',
                                         self.uplift_aero_coefficient_N_per_kmh2, 0.0))

    @property
    def mass_count(self):
        return len(self.masses_kg)

    def uplift_force(self, speed_kmh):
        """Static uplift F_l(v) = static + aero*v^2 on the last mass (Eq. 1), in N."""
        return self.uplift_static_N + self.uplift_aero_coefficient_N_per_kmh2 * float(speed_kmh) ** 2

    def mass_matrix(self):
        """M_p of Eq. (2)."""
        return np.diag(self.masses_kg)

    def _chain_matrix(self, values):
        # The tridiagonal pattern shared by C_p and K_p in Eq. (2).
        n = self.mass_count
        matrix = np.zeros((n, n))
        for i, value in enumerate(values):
            matrix[i, i] += value
            if i + 1 < n:
                matrix[i + 1, i + 1] += value
                matrix[i, i + 1] -= value
                matrix[i + 1, i] -= value
        return matrix

    def damping_matrix(self):
        """C_p of Eq. (2)."""
        return self._chain_matrix(self.dampings_Ns_per_m)

    def stiffness_matrix(self):
        """K_p of Eq. (2)."""
        return self._chain_matrix(self.stiffnesses_N_per_m)

    def state_space(self, catenary_stiffness_N_per_m=0.0):
        """Continuous state-space (A, B_w, B_u) of Eq. (11) with state [x1, x1', ..., xn, xn'].

        The catenary is the spring ``catenary_stiffness_N_per_m`` from the collector to ground
        (Eq. 10, F_pc = k x1), so A's (2,1) entry is -(k1 + k)/m1 as printed in Eq. (11).
        ``B_w`` is the disturbance force acting on the collector (B1 = [0, -1/m1, 0, ...]^T),
        ``B_u`` the control force on the last mass (B2 = [0, ..., 0, 1/mn]^T).
        """
        n = self.mass_count
        mass_inverse = np.diag(1.0 / np.asarray(self.masses_kg))
        stiffness = self.stiffness_matrix().copy()
        stiffness[0, 0] += catenary_stiffness_N_per_m
        damping = self.damping_matrix()
        A = np.zeros((2 * n, 2 * n))
        positions = np.arange(0, 2 * n, 2)
        velocities = positions + 1
        A[positions, velocities] = 1.0
        A[np.ix_(velocities, positions)] = -mass_inverse @ stiffness
        A[np.ix_(velocities, velocities)] = -mass_inverse @ damping
        B_w = np.zeros((2 * n, 1))
        B_w[1, 0] = -1.0 / self.masses_kg[0]
        B_u = np.zeros((2 * n, 1))
        B_u[2 * n - 1, 0] = 1.0 / self.masses_kg[-1]
        return A, B_w, B_u

    def to_dict(self):
        return {
            'name': self.name, 'description': self.description,
            'masses_kg': list(self.masses_kg), 'stiffnesses_N_per_m': list(self.stiffnesses_N_per_m),
            'dampings_Ns_per_m': list(self.dampings_Ns_per_m),
            'uplift': {'static_N': self.uplift_static_N,
                       'aero_coefficient_N_per_kmh2': self.uplift_aero_coefficient_N_per_kmh2},
        }


_TOP_KEYS = {'name', 'description', 'masses_kg', 'stiffnesses_N_per_m', 'dampings_Ns_per_m', 'uplift'}
_UPLIFT_KEYS = {'static_N', 'aero_coefficient_N_per_kmh2'}


def pantograph_from_dict(data, where='pantograph'):
    """Build :class:`PantographParameters` from a mapping as found in ``config/pantographs/*.yaml``."""
    reject_unknown_keys(where, data, _TOP_KEYS)
    for key in ('masses_kg', 'stiffnesses_N_per_m', 'dampings_Ns_per_m', 'uplift'):
        if key not in data:
            raise PantoInputError(f'{where}: missing key {key!r}')
    uplift = data['uplift']
    if not isinstance(uplift, dict):
        raise PantoInputError(f'{where}: uplift must be a mapping with static_N and aero_coefficient_N_per_kmh2')
    reject_unknown_keys(f'{where}: uplift', uplift, _UPLIFT_KEYS)
    if 'static_N' not in uplift:
        raise PantoInputError(f'{where}: missing key uplift.static_N')
    for key in ('masses_kg', 'stiffnesses_N_per_m', 'dampings_Ns_per_m'):
        if not isinstance(data[key], (list, tuple)):
            raise PantoInputError(f'{where}: {key} must be a list of numbers')
    return PantographParameters(
        name=safe_file_stem(data.get('name', 'custom'), f'{where}: name'), description=str(data.get('description', '')),
        masses_kg=tuple(data['masses_kg']), stiffnesses_N_per_m=tuple(data['stiffnesses_N_per_m']),
        dampings_Ns_per_m=tuple(data['dampings_Ns_per_m']), uplift_static_N=uplift['static_N'],
        uplift_aero_coefficient_N_per_kmh2=uplift.get('aero_coefficient_N_per_kmh2', 0.0))


def load_pantograph(name_or_path):
    """Load a pantograph by name (``config/pantographs/NAME.yaml``) or from a YAML path."""
    path = resolve_named_file('pantographs', name_or_path)
    return pantograph_from_dict(load_yaml_mapping(path), where=str(path))
