"""One typed scenario: everything that decides a run, validated on construction.

    from panto_sim.workbench import Scenario, run
    result = run(Scenario(speed_kmh=320.0, spans=12, control=True))
    result.statistics['std_N']

``Scenario`` is what ``panto simulate`` builds from its flags, what ``panto experiment`` and the
campaigns vary, and what :func:`Scenario.from_node_parameters` builds from the ROS parameters of
the node graph (the one mapping between the two; the golden test calls it). Field names are the
Python API and the campaign keys; bounds are checked here or by the settings classes they hold,
each bound in one place, and a bad value is one :class:`PantoInputError` line.
"""
import dataclasses
import typing

from panto_controller.control_law import ControllerSettings
from panto_controller.plugin import DEFAULT_CONTROLLER, load_controller_class
from panto_controller.supervisor import SupervisorSettings
from panto_estimator.estimator import EstimatorSettings
from panto_msgs_py.errors import PantoInputError, require_range
from panto_msgs_py.fault_spec import load_faults
from panto_msgs_py.param_schema import from_mapping, parameter_specs
from panto_msgs_py.scenario_params import (DEFAULT_DT_S, DEFAULT_ELEMENT_LENGTH_M, DEFAULT_LINE, DEFAULT_PANTOGRAPH,
                                           DEFAULT_SPANS, DEFAULT_SPEED_KMH)
from panto_sim.metrics import DEFAULT_ANALYSIS_SPANS
from panto_sim.params import PlantScenario
from panto_sim.sensors import SensorSettings



def parse_actuator(text):
    """``none`` | ``delay:STEPS`` | ``lag:SECONDS`` -> (kind, delay_steps, time_constant_s), or a one-line error."""
    kind, _, value = str(text).partition(':')
    try:
        if kind == 'none' and not value:
            return 'none', 0, 0.01
        if kind == 'delay' and value.isdigit():
            return 'delay', require_range('actuator delay', int(value), 0, 100000, unit='steps'), 0.01
        if kind == 'lag' and value:
            return 'lag', 0, require_range('actuator lag', float(value), 0.0, 10.0, low_open=True, unit='s')
    except ValueError:
        pass
    raise PantoInputError(f'actuator={text!r} must be none, delay:STEPS or lag:SECONDS, e.g. lag:0.01')


def _whole(name, value, low, high):
    upper = '2^63)' if high == 2 ** 63 - 1 else f'{high}]'
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer() \
            or not low <= value <= high:
        raise PantoInputError(f'{name}={value!r} must be a whole number in [{low}, {upper}')
    return int(value)


def _settings(cls, parameters):
    """``cls`` from the node parameters it declares (the others belong to other stages)."""
    names = {spec.name for spec in parameter_specs(cls)}
    return from_mapping(cls, {key: value for key, value in parameters.items() if key in names})


def _flag(name, value):
    if not isinstance(value, bool):
        raise PantoInputError(f'{name}={value!r} must be true or false')
    return value


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A run of the plant, passive or closed by the sensors -> estimator -> controller loop."""

    line: str = DEFAULT_LINE                          # name in config/lines or a path to a line YAML
    pantograph: str = DEFAULT_PANTOGRAPH              # name in config/pantographs or a path
    speed_kmh: float = DEFAULT_SPEED_KMH
    spans: int = DEFAULT_SPANS
    dt_s: float = DEFAULT_DT_S
    element_length_m: float = DEFAULT_ELEMENT_LENGTH_M
    mesh: str = PlantScenario.mesh                    # full | window (window_spans spans travelling with the pantograph)
    window_spans: int = PlantScenario.window_spans
    kernel: str = PlantScenario.kernel                # blas | numba (the step's whole-mesh passes compiled)
    unevenness: typing.Optional[tuple] = None         # (amplitude A m, wavelength m) of Eq. (26)
    presag_per_mille: typing.Optional[float] = None   # overrides the line file's contact-wire pre-sag
    seed: int = 0                                     # sensor noise: first child of SeedSequence(seed)
    control: bool = False
    controller: str = DEFAULT_CONTROLLER              # built-in name, module:Class, file.py:Class or entry point
    threshold: bool = False                           # Eq. (25); needs control
    thresholds_N: typing.Optional[tuple] = None       # (u_s, u_h, u_l); None = derived from an unprocessed run
    control_period_steps: int = 1                     # plant steps per control period (multi-rate)
    actuator: str = 'none'                            # none | delay:STEPS | lag:SECONDS (plant side)
    analysis_spans: int = DEFAULT_ANALYSIS_SPANS      # spans of the EN 50318 section, centred on the line
    distance_m: float = 0.0                           # stop after this distance travelled; 0 = the whole line
    duration_s: float = 0.0                           # stop after this simulated time; 0 = no limit
    gain_file: str = ''                               # a gain YAML instead of the synthesis
    gain_K: typing.Optional[tuple] = None             # an explicit gain (e.g. the paper's printed K)
    catenary_stiffness_N_per_m: typing.Optional[float] = None   # k_bar; None = config/stiffness/<line>.yaml
    model_pantograph: typing.Optional[str] = None     # what the estimator and the design believe in
    allow_supercritical: bool = False                 # run at or above the contact wire's wave speed (research)
    load_cell_noise_N: typing.Optional[float] = None  # sigma of a contact-force load cell for the estimator
                                                      # (offline only); None = displacements only (the paper)
    sensor_settings: SensorSettings = SensorSettings()
    estimator_settings: EstimatorSettings = EstimatorSettings()
    controller_settings: ControllerSettings = ControllerSettings()
    faults: typing.Optional[str] = None               # a faults YAML (config/faults/*.yaml); None = no faults
    supervisor_settings: SupervisorSettings = SupervisorSettings()

    def __post_init__(self):
        for name in ('line', 'pantograph'):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise PantoInputError(f'{name}={getattr(self, name)!r} must be a name in config/ or a YAML path')
        unevenness = self.unevenness
        if unevenness is not None:
            if not isinstance(unevenness, (tuple, list)) or len(unevenness) != 2:
                raise PantoInputError(f'unevenness={unevenness!r} must be (amplitude_m, wavelength_m)')
            unevenness = (require_range('unevenness amplitude', unevenness[0], 0.0, 0.5, unit='m'),
                          require_range('unevenness wavelength', unevenness[1], 0.0, 10000.0, unit='m'))
            object.__setattr__(self, 'unevenness', unevenness)
        # the plant's own bounds (speed, spans, dt, element length, unevenness, mesh), checked once, there
        object.__setattr__(self, 'window_spans', self.plant_scenario().window_spans)
        object.__setattr__(self, 'speed_kmh', float(self.speed_kmh))
        object.__setattr__(self, 'spans', int(self.spans))
        if self.presag_per_mille is not None:
            object.__setattr__(self, 'presag_per_mille',
                               require_range('presag_per_mille', self.presag_per_mille, 0.0, 20.0))
        object.__setattr__(self, 'seed', _whole('seed', self.seed, 0, 2 ** 63 - 1))
        _flag('control', self.control)
        controller = load_controller_class(self.controller)   # an unknown spec is one line, before any run
        if self.threshold and not getattr(controller, 'supports_thresholds', False):
            raise PantoInputError(f'threshold=on: controller={self.controller!r} does not apply Eq. (25) '
                                  '(hinf, hinf-paper, lqr and scheduled do)')
        _flag('threshold', self.threshold)
        _flag('allow_supercritical', self.allow_supercritical)
        if self.threshold and not self.control:
            raise PantoInputError('threshold=on needs control=on (Eq. 25 processes the controller force)')
        if self.thresholds_N is not None:
            if len(self.thresholds_N) != 3:
                raise PantoInputError(f'thresholds_N={self.thresholds_N!r} must be (u_s, u_h, u_l) in N')
            object.__setattr__(self, 'thresholds_N', tuple(
                require_range(f'thresholds_N[{i}]', v, -1e5, 1e5, unit='N') for i, v in enumerate(self.thresholds_N)))
        object.__setattr__(self, 'control_period_steps', _whole('control_period_steps', self.control_period_steps,
                                                                1, 1000))
        parse_actuator(self.actuator)
        object.__setattr__(self, 'analysis_spans', _whole('analysis_spans', self.analysis_spans, 1, self.spans))
        require_range('distance_m', self.distance_m, 0.0, 1e6, unit='m')
        require_range('duration_s', self.duration_s, 0.0, 1e6, unit='s')
        if self.gain_file and self.gain_K is not None:
            raise PantoInputError('give gain_file or gain_K, not both')
        if self.gain_K is not None:
            object.__setattr__(self, 'gain_K', tuple(require_range(f'gain_K[{i}]', v) for i, v in enumerate(self.gain_K)))
        if self.catenary_stiffness_N_per_m is not None:
            object.__setattr__(self, 'catenary_stiffness_N_per_m', require_range(
                'catenary_stiffness', self.catenary_stiffness_N_per_m, 0.0, 1e6, low_open=True, unit='N/m'))
        if self.faults is not None:
            if not isinstance(self.faults, str):
                raise PantoInputError(f'faults={self.faults!r} must be the path of a faults YAML or None')
            load_faults(self.faults)              # a bad file is one line here, not a traceback mid-run
        if self.load_cell_noise_N is not None:
            object.__setattr__(self, 'load_cell_noise_N', require_range('load_cell_noise_N', self.load_cell_noise_N,
                                                                        0.0, 1e4, low_open=True, unit='N'))
        for name, cls in (('sensor_settings', SensorSettings), ('estimator_settings', EstimatorSettings),
                          ('controller_settings', ControllerSettings), ('supervisor_settings', SupervisorSettings)):
            if not isinstance(getattr(self, name), cls):
                raise PantoInputError(f'{name} must be a {cls.__name__}')

    def plant_scenario(self):
        """The plant's part of the scenario (panto_sim.params.PlantScenario)."""
        amplitude, wavelength = self.unevenness if self.unevenness else (0.0, 0.0)
        return PlantScenario(speed_kmh=self.speed_kmh, spans=self.spans, dt_s=self.dt_s,
                             element_length_m=self.element_length_m, unevenness_amplitude_m=amplitude,
                             unevenness_wavelength_m=wavelength, mesh=self.mesh, window_spans=self.window_spans,
                             kernel=self.kernel)

    @property
    def control_dt_s(self):
        return self.dt_s * self.control_period_steps

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data, where='scenario'):
        """A scenario from a plain mapping (JSON / YAML: ``dataclasses.asdict`` of one, or a campaign's
        keys): nested settings as mappings, tuples as lists; an unknown key is a one-line error."""
        known = {field.name: field for field in dataclasses.fields(cls)}
        values = {}
        for key, value in dict(data).items():
            if key not in known:
                raise PantoInputError(f'{where}: unknown key {key!r}; allowed: {", ".join(known)}')
            settings = {'sensor_settings': SensorSettings, 'estimator_settings': EstimatorSettings,
                        'controller_settings': ControllerSettings,
                        'supervisor_settings': SupervisorSettings}.get(key)
            if settings is not None and isinstance(value, dict):
                value = from_mapping(settings, value, where=f'{where}: {key}')
            elif isinstance(value, list):
                value = tuple(value)
            values[key] = value
        return cls(**values)

    @classmethod
    def from_node_parameters(cls, parameters):
        """The scenario a node graph runs, from its ROS parameters (``{name: value}``, the /** and node blocks merged).

        Names are the nodes' (``speed``, ``dt``, ``sensor_noise_std``, ``filter_alpha``, ``u_max``,
        ``threshold_u_s``, ``actuator_model``, ...); absent ones take the nodes' defaults, which are
        the settings classes' defaults.
        """
        p = dict(parameters)
        if p.get('gain_file') and p.get('control') is False:
            p.pop('gain_file')
        amplitude, wavelength = p.get('unevenness_amplitude', 0.0), p.get('unevenness_wavelength', 0.0)
        kind = p.get('actuator_model', 'none')
        actuator = {'none': 'none', 'delay': f'delay:{p.get("actuator_delay_steps", 0)}',
                    'lag': f'lag:{p.get("actuator_time_constant", 0.01)!r}'}.get(kind, kind)
        threshold = bool(p.get('threshold', False))
        stiffness = p.get('catenary_stiffness')
        return cls(
            line=p.get('line', DEFAULT_LINE), pantograph=p.get('pantograph', DEFAULT_PANTOGRAPH),
            speed_kmh=p.get('speed', DEFAULT_SPEED_KMH), spans=p.get('spans', DEFAULT_SPANS),
            dt_s=p.get('dt', DEFAULT_DT_S), element_length_m=p.get('element_length', DEFAULT_ELEMENT_LENGTH_M),
            mesh=p.get('mesh', PlantScenario.mesh), window_spans=p.get('window_spans', PlantScenario.window_spans),
            kernel=p.get('kernel', PlantScenario.kernel),
            unevenness=(amplitude, wavelength) if amplitude > 0.0 else None,
            seed=p.get('seed', 0), control=bool(p.get('control', True)), threshold=threshold,
            controller=p.get('controller', DEFAULT_CONTROLLER),
            thresholds_N=(p.get('threshold_u_s', 0.0), p.get('threshold_u_h', 20.0), p.get('threshold_u_l', -20.0))
            if threshold else None,
            control_period_steps=p.get('control_period_steps', 1), actuator=actuator,
            analysis_spans=p.get('analysis_spans', DEFAULT_ANALYSIS_SPANS), gain_file=p.get('gain_file', ''),
            distance_m=p.get('distance_m', 0.0), duration_s=p.get('duration_s', 0.0),
            catenary_stiffness_N_per_m=stiffness if stiffness else None,
            sensor_settings=_settings(SensorSettings, p), estimator_settings=_settings(EstimatorSettings, p),
            controller_settings=_settings(ControllerSettings, p),
            faults=p.get('faults_file') or None, supervisor_settings=_settings(SupervisorSettings, p))
