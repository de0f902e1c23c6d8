"""The scenario parameters every panto node declares, as a pure schema (no rclpy).

:class:`ScenarioParameters` holds the parameters every node declares under the same names as the
``scripts/run_sil.sh`` flags (``line``, ``speed`` in km/h, ``spans``, ``pantograph``, ``seed``,
``control``, ``threshold``, ``dt``, ``control_period_steps``, ...). ``config/sil.yaml`` sets them
once in its ``/**`` block, so ``-p speed:=320.0`` after the params file overrides them for every
node (a node-specific key would beat a ``-p``: ros2-tooling.md, section 7). Its fields are also
what a ``/**`` key may name (panto_msgs_py.param_overrides).
"""
import dataclasses

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_msgs_py.param_schema import param_field

#: The scenario defaults (the offline Scenario takes the same ones).
DEFAULT_LINE = 'beijing_tianjin'
DEFAULT_PANTOGRAPH = 'dsa380'
DEFAULT_SPEED_KMH = 280.0
DEFAULT_SPANS = 12
DEFAULT_DT_S = 1e-3
DEFAULT_ELEMENT_LENGTH_M = 0.5
EXIT_FAILURE = 1
RECORDER_NODE = 'recorder'      # the recorder's node name: the plant waits for it (wait_for_recorder)
#: The node names of the panto graph: a params-file block (or ``-p node:name:=``) naming another
#: node is a typo rcl would silently apply to nobody (panto_msgs_py.param_overrides).
NODE_NAMES = ('plant', 'sensors', 'estimator', 'controller', RECORDER_NODE, 'replay')


@dataclasses.dataclass(frozen=True)
class ScenarioParameters:
    """Scenario parameters shared by the four nodes (and the run_sil.sh flags of the same names)."""

    line: str = param_field(DEFAULT_LINE, 'line name in config/lines or a path to a line YAML file', read_only=True)
    speed: float = param_field(DEFAULT_SPEED_KMH, 'train speed', 'km/h', 1.0, 500.0, read_only=True)
    spans: int = param_field(DEFAULT_SPANS, 'number of spans modelled', '', 3, 400, read_only=True)
    pantograph: str = param_field(DEFAULT_PANTOGRAPH, 'pantograph name in config/pantographs or a YAML path', read_only=True)
    dt: float = param_field(DEFAULT_DT_S, 'plant time step', 's', 1e-5, 1e-2, read_only=True)
    element_length: float = param_field(DEFAULT_ELEMENT_LENGTH_M, 'largest finite-element length of the catenary', 'm', 0.05, 10.0,
                                        read_only=True)
    unevenness_amplitude: float = param_field(0.0, 'contact-wire unevenness amplitude A of Eq. (26)', 'm', 0.0, 0.5,
                                              read_only=True)
    unevenness_wavelength: float = param_field(0.0, 'contact-wire unevenness wavelength of Eq. (26); 0 = none', 'm',
                                               0.0, 10000.0, read_only=True)
    control_period_steps: int = param_field(1, 'plant steps per control period m (control at steps k*m)', '', 1, 1000,
                                            read_only=True)
    seed: int = param_field(0, 'seed of the run (sensor noise: first child of SeedSequence(seed))', '', 0,
                            2 ** 63 - 1, read_only=True)
    control: bool = param_field(True, 'active control; false publishes 0 N each control step (passive)',
                                read_only=True)
    threshold: bool = param_field(False, 'threshold the command by Eq. (25) (u_s, u_h, u_l)', read_only=True)
    catenary_stiffness: float = param_field(0.0, 'k_bar of the estimator and controller models: design data of the '
                                                 'line (`panto design stiffness --line L --mean-only`; run_sil.sh '
                                                 'passes it); 0 = not given, refused by those nodes', 'N/m', 0.0, 1e6,
                                            read_only=True)

    def __post_init__(self):
        if self.unevenness_amplitude > 0.0 and self.unevenness_wavelength <= 0.0:
            raise PantoInputError('unevenness_wavelength must be > 0 m when unevenness_amplitude > 0 m')

    @property
    def control_dt_s(self):
        return self.dt * self.control_period_steps

    @property
    def dt_ns(self):
        return round(self.dt * 1e9)

    def load_pantograph(self):
        return load_pantograph(self.pantograph)


def check_dt_ns(params):
    """dt must be a whole number of nanoseconds: stamps t_k = k * dt_ns are exact integers."""
    dt_ns = params.dt_ns
    if abs(dt_ns - params.dt * 1e9) > 1e-6 * max(1.0, dt_ns):
        raise PantoInputError(f'dt={params.dt!r} s must be a whole number of nanoseconds')
    return dt_ns
