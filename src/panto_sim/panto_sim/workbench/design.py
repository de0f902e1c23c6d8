"""Design data of a line and a scenario: the plant, the catenary stiffness k_bar, the controller gain.

* :func:`build_plant`: the FE plant of a :class:`Scenario` (line, pantograph, pre-sag override);
* :func:`fit_catenary_stiffness`: Eq. (9), eight periodic Gaussians fitted to the static
  point-load stiffness of the central span of the line's own FE model;
* :func:`catenary_stiffness`: k_bar of a scenario, the span mean of that fit (see
  ``panto_controller.design`` on k(1) of Eq. 11). It is design data of the line, read from
  ``config/stiffness/<line>.yaml`` when that file was fitted on the same line (same
  :func:`line_digest`), else fitted once per process and line;
* :func:`scenario_gain`: the stock controller's gain for a scenario (``select_gain``, or an
  explicit K with the H-infinity norm it achieves as its gamma), cached per design inputs.
"""
import dataclasses
import functools
import hashlib
import json

import numpy as np

from panto_controller.control_law import Gain, select_gain
from panto_controller.design import build_design_model
from panto_controller.hinf_lmi import evaluate_gain
from panto_controller.stiffness_fit import fit_gaussian_stiffness, load_stiffness_yaml
from panto_msgs_py.config import config_dir
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.params import PlantScenario, check_speed_against_wave_speed, load_line, mesh_warning
from panto_sim.plant import Plant
from panto_sim.resources import check_run_memory, estimate_run_bytes, run_size

#: The stiffness fit is made on a 12-span model (the default scenario): the central span is then
#: five spans from either anchor, where the statics no longer see the ends.
STIFFNESS_FIT_SPANS = 12
STIFFNESS_FIT_POINTS = 97


def scenario_line(scenario):
    """The line of a scenario with its pre-sag override applied."""
    line = load_line(scenario.line)
    if scenario.presag_per_mille is not None:
        line = line.replace(contact_wire=dataclasses.replace(line.contact_wire,
                                                             presag_per_mille=scenario.presag_per_mille))
    return line


def check_scenario_limits(scenario, line=None, pantograph=None):
    """Refuse what the machine or the physics cannot run; returns the warnings (one line each).

    * memory: the histories and the FE model, estimated from the sizes before anything is built,
      against half of the memory available (panto_sim.resources);
    * speed: at or above the contact wire's wave speed sqrt(T/rho) the model is outside its regime
      (refused unless ``allow_supercritical``); above 70 % of it (EN 50119), a warning.
    """
    line = scenario_line(scenario) if line is None else line
    pantograph = load_pantograph(scenario.pantograph) if pantograph is None else pantograph
    steps, dofs, supports = run_size(line, scenario.plant_scenario())
    check_run_memory(estimate_run_bytes(steps, dofs, pantograph.mass_count, supports),
                     what=f'speed={scenario.speed_kmh:g} km/h, spans={scenario.spans}, dt={scenario.dt_s:g} s')
    warnings = [check_speed_against_wave_speed(line, scenario.speed_kmh, allow_supercritical=scenario.allow_supercritical),
                mesh_warning(scenario.plant_scenario())]
    return [warning for warning in warnings if warning]


def build_plant(scenario, line=None, pantograph=None):
    """The plant of ``scenario`` (panto_sim.plant.Plant), after :func:`check_scenario_limits`.

    ``line``, ``pantograph``: the scenario's, when the caller has loaded them already (each is a YAML
    file read and validated: the run reads it once).
    """
    line = scenario_line(scenario) if line is None else line
    pantograph = load_pantograph(scenario.pantograph) if pantograph is None else pantograph
    check_scenario_limits(scenario, line, pantograph)
    return Plant(line, pantograph, scenario.plant_scenario())


def line_digest(line):
    """sha256 of what decides a line's physics (every field but its name and description)."""
    fields = dataclasses.asdict(line)
    fields.pop('name')
    fields.pop('description')
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def catenary_stiffness_profile(plant, points=STIFFNESS_FIT_POINTS):
    """Static point-load stiffness along the central span of the plant's own FE line (slack handled)."""
    span = plant.line.span_m
    start = span * (plant.scenario.spans // 2)
    positions = start + np.linspace(0.0, span, points)
    return positions - start, plant.catenary.point_load_stiffness(positions)


def fit_catenary_stiffness(plant, points=STIFFNESS_FIT_POINTS, terms=8):
    """The 8-Gaussian fit of Eq. (9) to the plant's stiffness profile (panto_controller.stiffness_fit)."""
    positions, stiffness = catenary_stiffness_profile(plant, points)
    return fit_gaussian_stiffness(positions, stiffness, plant.line.span_m, terms=terms)


def stiffness_fit_plant(line, spans=STIFFNESS_FIT_SPANS):
    """The plant the stiffness fit of ``line`` is made on (neither speed nor pantograph enter the statics)."""
    return Plant(line, load_pantograph('dsa380'), PlantScenario(speed_kmh=100.0, spans=spans))


def stored_stiffness(line):
    """The stored fit of ``line`` (config/stiffness/<name>.yaml) when it was made on this very line, else None."""
    path = config_dir() / 'stiffness' / f'{line.name}.yaml'
    if not path.is_file():
        return None
    stored = load_stiffness_yaml(path)
    return stored.fit if stored.meta.get('line_digest') == line_digest(line) else None


@functools.lru_cache(maxsize=32)
def _fit_of(line):
    fit = stored_stiffness(line)
    return fit if fit is not None else fit_catenary_stiffness(stiffness_fit_plant(line))


def _stiffness_of(line):
    return float(_fit_of(line).mean_stiffness)


def scenario_stiffness_fit(scenario):
    """The Eq. (9) fit k(s) of the scenario's line: the stored one when it matches the line, else fitted once."""
    return _fit_of(scenario_line(scenario))


def catenary_stiffness(scenario, line=None):
    """k_bar of ``scenario`` in N/m: its explicit value, else the span mean of the line's Eq. (9) fit.

    ``line``: the scenario's line (:func:`scenario_line`) when the caller has loaded it already.
    """
    if scenario.catenary_stiffness_N_per_m is not None:
        return float(scenario.catenary_stiffness_N_per_m)
    return _stiffness_of(scenario_line(scenario) if line is None else line)


@functools.lru_cache(maxsize=64)
def _synthesised(pantograph, k_bar, settings):
    return select_gain(settings, pantograph, catenary_stiffness_N_per_m=k_bar)


@functools.lru_cache(maxsize=64)
def _achieved_gamma(pantograph, k_bar, dx_max, K):
    """||T_z1w||_inf of u = K x on the design model (Eq. 11): the gamma an explicit gain achieves."""
    return float(evaluate_gain(build_design_model(pantograph, k_bar, dx_max), np.asarray(K)).hinf_norm)


def scenario_gain(scenario, k_bar):
    """The gain the stock controller runs in ``scenario`` (None when control is off)."""
    if not scenario.control:
        return None
    pantograph = load_pantograph(scenario.model_pantograph or scenario.pantograph)
    if scenario.gain_K is not None:
        if len(scenario.gain_K) != 2 * pantograph.mass_count:
            raise PantoInputError(f'gain_K has {len(scenario.gain_K)} gains; pantograph {pantograph.name} needs '
                                  f'{2 * pantograph.mass_count}')
        return Gain(K=scenario.gain_K, gamma=_achieved_gamma(pantograph, k_bar, scenario.controller_settings.dx_max,
                                                             scenario.gain_K),
                    u_max_N=scenario.controller_settings.u_max, source='gain_K')
    if scenario.gain_file:
        return select_gain(scenario.controller_settings, pantograph, catenary_stiffness_N_per_m=k_bar,
                           gain_file=scenario.gain_file)
    return _synthesised(pantograph, k_bar, scenario.controller_settings)
