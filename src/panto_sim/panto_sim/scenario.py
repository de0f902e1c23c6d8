"""From user-level scenario choices to the plant and the loop settings (shared by CLI and nodes).

    plant = build_plant(line='beijing_tianjin', speed_kmh=280, spans=12)
    settings = build_loop_settings(plant, control=True, threshold=False, seed=0)

The controller gain is synthesised at start-up from the LMIs (Eqs. 21-23) on the control-oriented
model whose catenary spring k_bar is the span mean of the Eq. (9) fit of this line's own FE
stiffness, unless a gain file is given. Thresholds of Eq. (25), when asked for and not given,
come from an unprocessed controlled run of the same scenario (``derive_thresholds``).
"""
import dataclasses

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.closed_loop import DEFAULT_SEED, LoopSettings, default_catenary_stiffness, run_closed_loop
from panto_sim.params import PlantScenario, load_line
from panto_sim.plant import Plant

DEFAULT_LINE = 'beijing_tianjin'
DEFAULT_PANTOGRAPH = 'dsa380'


@dataclasses.dataclass(frozen=True)
class ControllerDesignOptions:
    """Design weights of the H-infinity synthesis (panto_controller.hinf_lmi defaults)."""

    u_max_N: float = 100.0
    dx_max_m: float = 0.01
    rho_N2s: float = 300.0


def build_plant(line=DEFAULT_LINE, speed_kmh=280.0, spans=12, pantograph=DEFAULT_PANTOGRAPH, dt_s=1e-3,
                element_length_m=0.5, unevenness=None, presag_per_mille=None):
    line_parameters = load_line(line) if isinstance(line, str) else line
    if presag_per_mille is not None:
        wire = line_parameters.contact_wire
        line_parameters = line_parameters.replace(contact_wire=dataclasses.replace(wire, presag_per_mille=presag_per_mille))
    pantograph_parameters = load_pantograph(pantograph) if isinstance(pantograph, str) else pantograph
    amplitude, wavelength = unevenness if unevenness else (0.0, 0.0)
    scenario = PlantScenario(speed_kmh=speed_kmh, spans=spans, dt_s=dt_s, element_length_m=element_length_m,
                             unevenness_amplitude_m=amplitude, unevenness_wavelength_m=wavelength)
    return Plant(line_parameters, pantograph_parameters, scenario)


def design_gain(plant, options=ControllerDesignOptions(), model_pantograph=None, catenary_stiffness=None):
    """(K, gamma, k_bar) of the multi-objective H-infinity design for this plant's line."""
    from panto_controller.hinf_lmi import design_controller
    k_bar = default_catenary_stiffness(plant) if catenary_stiffness is None else float(catenary_stiffness)
    design = design_controller(model_pantograph or plant.pantograph, k_bar, u_max=options.u_max_N,
                               dx_max=options.dx_max_m, rho=options.rho_N2s)
    return tuple(float(v) for v in design.K), float(design.gamma), k_bar, design


def build_loop_settings(plant, *, control=True, threshold=False, seed=DEFAULT_SEED, gain_file=None,
                        thresholds=None, options=ControllerDesignOptions(), model_pantograph=None,
                        catenary_stiffness=None, **overrides):
    """LoopSettings for this plant: gain designed (or loaded), thresholds derived (or given)."""
    if gain_file:
        from panto_controller.design import load_gain_yaml
        gain = load_gain_yaml(gain_file)
        K, gamma = tuple(gain.K), float(gain.gamma)
        k_bar = float(gain.catenary_stiffness_N_per_m) if catenary_stiffness is None else float(catenary_stiffness)
        u_max = float(gain.u_max_N)
    elif control:
        K, gamma, k_bar, _ = design_gain(plant, options, model_pantograph, catenary_stiffness)
        u_max = options.u_max_N
    else:
        K, gamma = (), float('nan')
        k_bar = default_catenary_stiffness(plant) if catenary_stiffness is None else float(catenary_stiffness)
        u_max = options.u_max_N
    settings = LoopSettings(catenary_stiffness_N_per_m=k_bar, K=K, gamma=gamma, control=control, seed=seed,
                            u_max_N=u_max, **overrides)
    if threshold:
        if not control:
            raise PantoInputError('threshold=on needs control=on (Eq. 25 processes the controller force)')
        if thresholds is None:
            thresholds = derive_run_thresholds(plant, settings)
        settings = settings.replace(threshold=True, thresholds_N=tuple(float(v) for v in thresholds))
    return settings


def derive_run_thresholds(plant, settings):
    """(u_s, u_h, u_l) of Eq. (25) from the unprocessed force of a controlled run of this scenario."""
    from panto_controller.actuation import derive_thresholds
    unprocessed = run_closed_loop(plant, settings.replace(threshold=False, thresholds_N=()))
    return derive_thresholds(unprocessed.commanded_force_N[1:])
