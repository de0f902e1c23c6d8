"""Catenary (line) description and the plant scenario, as frozen, validated dataclasses.

A line file (``config/lines/NAME.yaml``) describes one span of a simple chain catenary that repeats
along the line; the scenario says how many spans to build, how fast the pantograph runs and how
the model is discretised. Every value is checked on construction and a bad one raises a one-line
:class:`~panto_msgs_py.errors.PantoInputError` naming it and its allowed range.
"""
import dataclasses
import importlib.util
import math

from panto_msgs_py.config import load_yaml_mapping, reject_unknown_keys, resolve_named_file
from panto_msgs_py.errors import PantoInputError, require_finite, require_range
from panto_msgs_py.output_files import safe_file_stem
from panto_msgs_py.strict_yaml import refuse_bool


def _number(name, value, *bounds, **options):
    """``require_range`` that also refuses a boolean: YAML ``true`` is not the number 1."""
    return require_range(name, refuse_bool(name, value), *bounds, **options)


@dataclasses.dataclass(frozen=True)
class WireParameters:
    tension_N: float
    mass_per_m_kg: float
    EI_Nm2: float
    presag_per_mille: float = 0.0     # contact wire only: mid-span pre-sag in 1/1000 of the span


@dataclasses.dataclass(frozen=True)
class LineParameters:
    """One repeating span of a simple chain catenary (SI units)."""

    name: str
    span_m: float
    encumbrance_m: float
    contact_wire: WireParameters
    messenger_wire: WireParameters
    dropper_positions_m: tuple
    dropper_stiffness_N_per_m: float
    dropper_contact_clamp_mass_kg: float
    dropper_messenger_clamp_mass_kg: float
    steady_arm_stiffness_N_per_m: float
    steady_arm_mass_kg: float
    messenger_support_stiffness_N_per_m: float
    damping_ratio: float
    damping_f1_Hz: float
    damping_f2_Hz: float
    contact_stiffness_N_per_m: float
    stagger_m: float = 0.0
    description: str = ''

    def __post_init__(self):
        where = f'line {self.name}'
        span = _number(f'{where}: span_m', self.span_m, 1.0, 500.0, unit='m')
        _number(f'{where}: encumbrance_m', self.encumbrance_m, 0.0, 10.0, low_open=True, unit='m')
        for wire_name in ('contact_wire', 'messenger_wire'):
            wire = getattr(self, wire_name)
            _number(f'{where}: {wire_name}.tension_N', wire.tension_N, 0.0, 1e6, low_open=True, unit='N')
            _number(f'{where}: {wire_name}.mass_per_m_kg', wire.mass_per_m_kg, 0.0, 100.0, low_open=True, unit='kg/m')
            _number(f'{where}: {wire_name}.EI_Nm2', wire.EI_Nm2, 0.0, 1e5, unit='N m^2')
        _number(f'{where}: contact_wire.presag_per_mille', self.contact_wire.presag_per_mille, 0.0, 20.0)
        positions = tuple(_number(f'{where}: droppers.positions_m[{index}]', p)
                          for index, p in enumerate(self.dropper_positions_m))
        if not positions:
            raise PantoInputError(f'{where}: droppers.positions_m must list at least one dropper')
        for index, position in enumerate(positions):
            _number(f'{where}: droppers.positions_m[{index}]', position, 0.0, span, low_open=True, high_open=True, unit='m')
        if any(b <= a for a, b in zip(positions, positions[1:])):
            raise PantoInputError(f'{where}: droppers.positions_m must be strictly increasing, got {list(positions)}')
        object.__setattr__(self, 'dropper_positions_m', positions)
        _number(f'{where}: droppers.stiffness_N_per_m', self.dropper_stiffness_N_per_m, 0.0, 1e9, low_open=True, unit='N/m')
        _number(f'{where}: droppers.contact_clamp_mass_kg', self.dropper_contact_clamp_mass_kg, 0.0, 100.0, unit='kg')
        _number(f'{where}: droppers.messenger_clamp_mass_kg', self.dropper_messenger_clamp_mass_kg, 0.0, 100.0, unit='kg')
        _number(f'{where}: steady_arm.stiffness_N_per_m', self.steady_arm_stiffness_N_per_m, 0.0, 1e9, unit='N/m')
        _number(f'{where}: steady_arm.mass_kg', self.steady_arm_mass_kg, 0.0, 100.0, unit='kg')
        _number(f'{where}: messenger_support.stiffness_N_per_m', self.messenger_support_stiffness_N_per_m, 0.0, 1e12,
                      low_open=True, unit='N/m')
        _number(f'{where}: damping.ratio', self.damping_ratio, 0.0, 0.5)
        f1 = _number(f'{where}: damping.f1_Hz', self.damping_f1_Hz, 0.0, 1e3, low_open=True, unit='Hz')
        _number(f'{where}: damping.f2_Hz', self.damping_f2_Hz, f1, 1e4, low_open=True, unit='Hz')
        _number(f'{where}: contact_stiffness_N_per_m', self.contact_stiffness_N_per_m, 0.0, 1e9, low_open=True, unit='N/m')

    @property
    def presag_m(self):
        """Mid-span pre-sag of the contact wire, m."""
        return self.contact_wire.presag_per_mille * 1e-3 * self.span_m

    def rayleigh_coefficients(self):
        """(alpha, beta) of C = alpha M + beta K with the damping ratio met at f1 and f2."""
        w1 = 2 * math.pi * self.damping_f1_Hz
        w2 = 2 * math.pi * self.damping_f2_Hz
        zeta = self.damping_ratio
        return 2 * zeta * w1 * w2 / (w1 + w2), 2 * zeta / (w1 + w2)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


_LINE_KEYS = {'name', 'description', 'span_m', 'encumbrance_m', 'stagger_m', 'contact_wire', 'messenger_wire',
              'droppers', 'steady_arm', 'messenger_support', 'damping', 'contact_stiffness_N_per_m'}
_SECTIONS = {
    'contact_wire': {'tension_N', 'mass_per_m_kg', 'EI_Nm2', 'presag_per_mille'},
    'messenger_wire': {'tension_N', 'mass_per_m_kg', 'EI_Nm2'},
    'droppers': {'positions_m', 'stiffness_N_per_m', 'contact_clamp_mass_kg', 'messenger_clamp_mass_kg'},
    'steady_arm': {'stiffness_N_per_m', 'mass_kg'},
    'messenger_support': {'stiffness_N_per_m'},
    'damping': {'ratio', 'f1_Hz', 'f2_Hz'},
}


def line_from_dict(data, where='line'):
    """Build :class:`LineParameters` from the mapping of a line YAML file (strict keys)."""
    reject_unknown_keys(where, data, _LINE_KEYS)
    for section, keys in _SECTIONS.items():
        if section not in data:
            raise PantoInputError(f'{where}: missing section {section!r}')
        if not isinstance(data[section], dict):
            raise PantoInputError(f'{where}: {section} must be a mapping')
        reject_unknown_keys(f'{where}: {section}', data[section], keys)
        required = keys - {'presag_per_mille'}
        missing = sorted(required - set(data[section]))
        if missing:
            raise PantoInputError(f'{where}: missing key {section}.{missing[0]}')
    for key in ('span_m', 'encumbrance_m', 'contact_stiffness_N_per_m'):
        if key not in data:
            raise PantoInputError(f'{where}: missing key {key!r}')
    positions = data['droppers']['positions_m']
    if not isinstance(positions, (list, tuple)):
        raise PantoInputError(f'{where}: droppers.positions_m must be a list of positions in m')
    cw, mw = data['contact_wire'], data['messenger_wire']
    return LineParameters(
        name=safe_file_stem(data.get('name', 'custom'), f'{where}: name'), description=str(data.get('description', '')),
        span_m=data['span_m'], encumbrance_m=data['encumbrance_m'], stagger_m=data.get('stagger_m', 0.0),
        contact_wire=WireParameters(cw['tension_N'], cw['mass_per_m_kg'], cw['EI_Nm2'], cw.get('presag_per_mille', 0.0)),
        messenger_wire=WireParameters(mw['tension_N'], mw['mass_per_m_kg'], mw['EI_Nm2']),
        dropper_positions_m=tuple(positions),
        dropper_stiffness_N_per_m=data['droppers']['stiffness_N_per_m'],
        dropper_contact_clamp_mass_kg=data['droppers']['contact_clamp_mass_kg'],
        dropper_messenger_clamp_mass_kg=data['droppers']['messenger_clamp_mass_kg'],
        steady_arm_stiffness_N_per_m=data['steady_arm']['stiffness_N_per_m'],
        steady_arm_mass_kg=data['steady_arm']['mass_kg'],
        messenger_support_stiffness_N_per_m=data['messenger_support']['stiffness_N_per_m'],
        damping_ratio=data['damping']['ratio'], damping_f1_Hz=data['damping']['f1_Hz'],
        damping_f2_Hz=data['damping']['f2_Hz'],
        contact_stiffness_N_per_m=data['contact_stiffness_N_per_m'])


def load_line(name_or_path):
    """Load a line by name (``config/lines/NAME.yaml``) or from a YAML path."""
    path = resolve_named_file('lines', name_or_path)
    return line_from_dict(load_yaml_mapping(path), where=str(path))


MESH_KINDS = ('full', 'window')
#: Longest line on which the travelling window (the default 30 spans: 14 behind the pantograph's span, 15
#: ahead) is validated against the full mesh: issue 11's acceptance, sigma(F) within 0.5 % and every EN 50318
#: statistic within 1 % at 280, 320 and 360 km/h, met on 36, 50, 100 and 200 spans (plant.py's docstring,
#: bench/window.py); up to 30 spans the window is the full mesh.
WINDOW_MESH_VALID_SPANS = 200


def mesh_warning(scenario):
    """One line when the travelling window is used beyond where it is validated, else None.

    Validated: a window of at least the default spans (a longer one errs less: 23, 26, 30 spans give
    1.2, 0.64, 0.41 % as the largest sigma error of a 2-span section on 100 spans at 320 km/h) on a line
    of at most WINDOW_MESH_VALID_SPANS spans; a window covering the line is the full mesh. Measured on
    Beijing-Tianjin with the DSA380: on another line or pantograph, check it with
    ``bench/window.py --line L --pantograph P``.
    """
    if scenario.mesh != 'window' or scenario.window_spans >= scenario.spans:
        return None
    validated = PlantScenario.window_spans
    if scenario.window_spans < validated:
        return (f'mesh=window with window_spans={scenario.window_spans} is shorter than the {validated} spans validated '
                f'against the full mesh (sigma(F) within 0.5 %, EN 50318 statistics within 1 %); a 10-span window '
                f'differs by up to 3.6 % in sigma(F) and 6.7 % in the minima on 50-100 spans: treat it as experimental')
    if scenario.spans > WINDOW_MESH_VALID_SPANS:
        return (f'mesh=window is validated against the full mesh up to {WINDOW_MESH_VALID_SPANS} spans (sigma(F) within '
                f'0.5 %, EN 50318 statistics within 1 %); {scenario.spans} spans are not checked')
    return None


#: How a step's passes over the whole mesh run: 'blas' numpy and BLAS calls (newmark.py, banded.py);
#: 'numba' compiled loops (compiled.py, numba's on-disk cache), equal to 'blas' to round-off.
KERNELS = ('blas', 'numba')
NUMBA_MISSING = ("kernel='numba' needs numba, which is not installed: .venv/bin/pip install -r requirements.txt "
                 "-c constraints.txt (they pin numba and llvmlite), or use kernel='blas'")


@dataclasses.dataclass(frozen=True)
class PlantScenario:
    """How the plant is built and run: spans, speed, discretisation, contact-wire unevenness."""

    speed_kmh: float = 280.0
    spans: int = 12
    dt_s: float = 1e-3
    element_length_m: float = 0.5
    unevenness_amplitude_m: float = 0.0     # A of Eq. (26)
    unevenness_wavelength_m: float = 0.0    # lambda of Eq. (26); 0 = no unevenness
    newmark_beta: float = 0.25              # average acceleration: unconditionally stable, no numerical damping
    newmark_gamma: float = 0.5
    # 'full': the whole line is meshed. 'window': only window_spans spans around the pantograph, the
    # window sliding by whole spans with absorbing ends (plant.py), so a step costs the same on any
    # line length; a window of at least ``spans`` spans is the full mesh. The default 30 spans is
    # validated against the full mesh up to WINDOW_MESH_VALID_SPANS (200) spans; a shorter window is
    # cheaper and less exact (10 spans: sigma off by up to 3.6 % on 50-100 spans, plant.py).
    mesh: str = 'full'
    window_spans: int = 30
    kernel: str = 'blas'                    # KERNELS: 'numba' compiles the step's whole-mesh passes (compiled.py)

    def __post_init__(self):
        if self.mesh not in MESH_KINDS:
            raise PantoInputError(f'mesh={self.mesh!r} must be one of {", ".join(MESH_KINDS)}')
        if isinstance(self.window_spans, bool) or not require_finite('window_spans', self.window_spans).is_integer():
            raise PantoInputError(f'window_spans={self.window_spans!r} must be a whole number of spans in [3, 400]')
        object.__setattr__(self, 'window_spans', int(self.window_spans))
        require_range('window_spans', self.window_spans, 3, 400)
        _number('speed', self.speed_kmh, 1.0, 500.0, unit='km/h')
        if isinstance(self.spans, bool) or not require_finite('spans', self.spans).is_integer():
            raise PantoInputError(f'spans={self.spans!r} must be a whole number of spans in [3, 400]')
        object.__setattr__(self, 'spans', int(self.spans))
        _number('spans', self.spans, 3, 400)
        _number('dt', self.dt_s, 1e-5, 1e-2, unit='s')
        _number('element_length', self.element_length_m, 0.05, 10.0, unit='m')
        _number('unevenness amplitude', self.unevenness_amplitude_m, 0.0, 0.5, unit='m')
        _number('unevenness wavelength', self.unevenness_wavelength_m, 0.0, 10000.0, unit='m')
        if self.unevenness_amplitude_m > 0 and self.unevenness_wavelength_m <= 0:
            raise PantoInputError('unevenness wavelength must be > 0 m when the amplitude is > 0')
        gamma = _number('newmark_gamma', self.newmark_gamma, 0.5, 1.0)
        _number('newmark_beta', self.newmark_beta, 0.25 * (gamma + 0.5) ** 2, 0.5)
        if self.kernel not in KERNELS:
            raise PantoInputError(f'kernel={self.kernel!r} must be one of {", ".join(KERNELS)}')
        if self.kernel == 'numba' and importlib.util.find_spec('numba') is None:    # found, not imported (0.3 s)
            raise PantoInputError(NUMBA_MISSING)

    @property
    def speed_m_per_s(self):
        return self.speed_kmh / 3.6

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------------------------------ physics limits
#: EN 50119 (contact line design, clause on dynamic behaviour): the operating speed stays below 70 % of
#: the contact wire's wave propagation speed, where the wave ahead of the pantograph stops being small.
WAVE_SPEED_SHARE_LIMIT = 0.7


def contact_wire_wave_speed_kmh(line):
    """Transverse wave speed of the tensioned contact wire, c = sqrt(T/rho), in km/h (EI neglected)."""
    wire = line.contact_wire
    return math.sqrt(wire.tension_N / wire.mass_per_m_kg) * 3.6


def check_speed_against_wave_speed(line, speed_kmh, *, allow_supercritical=False):
    """Return a one-line warning above 70 % of the wave speed (else None); refuse at or above 100 %.

    At or above c the pantograph outruns the wave it excites (Doppler factor 1/(1 - v/c) unbounded):
    the model is outside the regime the line is built for, so it runs only with ``allow_supercritical``.
    """
    speed = require_finite('speed', speed_kmh)
    wave = contact_wire_wave_speed_kmh(line)
    if speed >= wave and not allow_supercritical:
        raise PantoInputError(
            f"speed={speed:g} km/h is at or above the contact wire's wave speed {wave:.1f} km/h (sqrt(T/rho)) "
            f'of line {line.name}; pass --allow-supercritical to run it anyway')
    if speed > WAVE_SPEED_SHARE_LIMIT * wave:
        return (f"speed={speed:g} km/h is {100.0 * speed / wave:.0f} % of the contact wire's wave speed {wave:.1f} km/h "
                f'(sqrt(T/rho)) of line {line.name}; EN 50119 asks for at most 70 % ({WAVE_SPEED_SHARE_LIMIT * wave:.1f} km/h)')
    return None
