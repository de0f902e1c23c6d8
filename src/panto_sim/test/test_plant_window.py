"""The travelling window of spans (PlantScenario mesh 'window') against the full mesh, its absorbing ends and its size."""
import numpy as np
import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.catenary import Catenary
from panto_sim.contact import ELEMENT_BATCH
from panto_sim.metrics import STATISTIC_KEYS, run_figures
from panto_sim.newmark import CatenaryNewmark, NewmarkCoefficients
from panto_sim.offline import simulate
from panto_sim.params import WINDOW_MESH_VALID_SPANS, PlantScenario, WireParameters, mesh_warning
from panto_sim.plant import Plant


def test_window_matches_the_full_mesh_on_sigma_and_every_en50318_statistic(beijing_tianjin, dsa380):
    # The default 30-span window slides six times on a 36-span line (as the pantograph enters spans
    # 15-20), twice before the EN 50318 section (the two central spans, 17-19) and twice in it. Tolerances: issue 11's acceptance, sigma within
    # 0.5 %, every statistic within 1 %. 320 km/h is the hardest of 280-360 km/h (the precursor ahead
    # decays slowest: plant.py's docstring). Measured: every statistic within 0.005 % (bench/window.py:
    # within 0.5 / 1 % on 100 and 200 spans, too slow for a unit test). The former 10-span window fails
    # here (sigma -0.98 %, statistical minimum +1.46 %), so the tolerances tell the two apart.
    scenario = PlantScenario(speed_kmh=320.0, spans=36)
    full = run_figures(simulate(Plant(beijing_tianjin, dsa380, scenario)))
    windowed_plant = Plant(beijing_tianjin, dsa380, scenario.replace(mesh='window'))
    window = run_figures(simulate(windowed_plant))
    assert (windowed_plant.mesh_spans, windowed_plant.window_spans_behind) == (30, 14)

    def within_acceptance(figures):
        return abs(figures['std_N'] / full['std_N'] - 1.0) <= 5e-3 and all(
            abs(figures[key] - full[key]) <= (1e-2 * abs(full[key]) if full[key] else 1e-9) for key in STATISTIC_KEYS)

    assert within_acceptance(window), {key: (window[key], full[key]) for key in STATISTIC_KEYS}
    # The window is really a different model (else the check above proves nothing): not bit-identical.
    assert window['std_N'] != full['std_N']
    short = run_figures(simulate(Plant(beijing_tianjin, dsa380, scenario.replace(mesh='window', window_spans=10))))
    assert not within_acceptance(short)


def test_the_window_warns_where_it_is_not_validated():
    valid = PlantScenario(spans=WINDOW_MESH_VALID_SPANS, mesh='window')
    assert valid.window_spans == 30
    assert mesh_warning(valid) is None
    longer = valid.replace(spans=WINDOW_MESH_VALID_SPANS + 1)
    assert f'up to {WINDOW_MESH_VALID_SPANS} spans' in mesh_warning(longer)
    assert mesh_warning(longer.replace(mesh='full')) is None
    assert mesh_warning(longer.replace(window_spans=WINDOW_MESH_VALID_SPANS + 1)) is None     # covers the line
    assert 'window_spans=10 is shorter than the 30 spans validated' in mesh_warning(valid.replace(spans=50, window_spans=10))
    assert mesh_warning(valid.replace(spans=10, window_spans=10)) is None                        # covers the line


@pytest.mark.parametrize('window_spans, behind', [(30, 14), (10, 4), (7, 3), (6, 2)])
def test_the_window_keeps_its_longer_part_ahead(beijing_tianjin, dsa380, window_spans, behind):
    # (window_spans - 1) // 2 whole spans behind the pantograph's span, the rest ahead, clamped to the line.
    spans = 100
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(spans=spans, mesh='window', window_spans=window_spans))
    span = beijing_tianjin.span_m
    assert plant.window_spans_behind == behind
    assert plant.first_span_at((50 + 0.3) * span) == 50 - behind
    assert plant.first_span_at(0.5 * span) == 0                                   # at the start: the rear anchor
    assert plant.first_span_at((spans - 0.5) * span) == spans - window_spans      # at the end: the front anchor


def test_a_window_as_long_as_the_line_is_the_full_mesh_bit_for_bit(beijing_tianjin, dsa380):
    scenario = PlantScenario(speed_kmh=320.0, spans=5)
    full = simulate(Plant(beijing_tianjin, dsa380, scenario), steps=800)
    whole = simulate(Plant(beijing_tianjin, dsa380, scenario.replace(mesh='window', window_spans=7)), steps=800)
    np.testing.assert_array_equal(whole.contact_force_N, full.contact_force_N)
    assert whole.dofs == full.dofs


def test_the_active_system_does_not_grow_with_the_line(beijing_tianjin, dsa380):
    # Start mid-way along a 40- and a 100-span line: the window has open ends on both sides and slides
    # as the pantograph moves on; its DOF count is that of a 30-span mesh, whatever the line's length.
    span = beijing_tianjin.span_m
    sizes = {}
    for spans in (40, 100):
        plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=360.0, spans=spans, mesh='window'),
                      start_position_m=(spans // 2 + 0.9) * span)
        state = plant.initial_state()
        first_spans = {state.first_span}
        for _ in range(int(1.5 * span / plant.speed / plant.dt)):        # 1.5 spans: at least one slide
            state, outputs = plant.step(state, 0.0)
            first_spans.add(state.first_span)
            assert len(state.y) == 3 * plant.catenary.dof_count
        assert len(first_spans) >= 2
        assert len(outputs.support_uplift_m) == spans + 1                 # outputs still cover the whole line
        sizes[spans] = {section.catenary.dof_count for section in plant.sections.values()}
    assert sizes[40] == sizes[100]
    # Both ends open: every node's 4 DOFs are free; 30 spans of the 0.5 m mesh.
    nodes = Catenary(beijing_tianjin, 30, 0.5).mesh.node_count
    assert sizes[100] == {4 * nodes}


def test_open_ends_absorb_a_wave_leaving_the_window(beijing_tianjin):
    # A pulse on a lone, undamped, bending-free contact wire runs into the end. A pinned end reflects
    # it whole (energy kept); the dashpot sqrt(T rho) is the impedance of the wire beyond, so the
    # wave leaves (d'Alembert): what stays is the discretisation's reflection, O((k h)^2), small
    # for a pulse 10 elements wide.
    line = beijing_tianjin.replace(damping_ratio=0.0, dropper_stiffness_N_per_m=1e-6, steady_arm_stiffness_N_per_m=0.0,
                                   steady_arm_mass_kg=0.0, dropper_contact_clamp_mass_kg=0.0,
                                   contact_wire=WireParameters(27000.0, 1.083, 0.0, 0.0))
    coefficients = NewmarkCoefficients.of(2.5e-4, 0.25, 0.5)
    remaining = {}
    for open_ends in ((False, False), (True, True)):
        catenary = Catenary(line, 3, 0.5, open_ends)
        newmark = CatenaryNewmark(catenary.K, catenary.M, 0.0, 0.0, coefficients, catenary.boundary_damping)
        n = catenary.dof_count
        x = catenary.mesh.node_x
        cw_w = catenary.reduced_index[4 * np.arange(len(x))]
        cw_theta = catenary.reduced_index[4 * np.arange(len(x)) + 1]
        centre, width = x[-1] - 20.0, 2.5                   # 20 m from the right end
        bump = 0.01 * np.exp(-((x - centre) / width) ** 2)
        y = np.zeros(3 * n)
        inside = cw_w >= 0
        # A right-running wave: u = f(x - c t), so v = -c f'(x - c t).
        slope = -2.0 * (x - centre) / width ** 2 * bump
        c = np.sqrt(27000.0 / 1.083)
        y[cw_w[inside]] = bump[inside]
        y[cw_theta[cw_theta >= 0]] = slope[cw_theta >= 0]
        y[n + cw_w[inside]] = -c * slope[inside]
        y[n + cw_theta[cw_theta >= 0]] = 0.0

        def energy(y):
            u, v = y[:n], y[n:2 * n]
            return 0.5 * v @ (catenary.M @ v) + 0.5 * u @ (catenary.K @ u)

        start = energy(y)
        for _ in range(int(60.0 / c / coefficients.dt)):   # 60 m of travel: into the end and 40 m back
            y_new = np.empty(3 * n)
            newmark.free_response(y, y_new[:n])
            newmark.update_rates(y, y_new)
            y = y_new
        remaining[open_ends] = energy(y) / start
    assert remaining[(False, False)] == pytest.approx(1.0, abs=0.02)      # the pinned end keeps it all
    assert remaining[(True, True)] < 0.01


@pytest.mark.parametrize('changes, message', [
    ({'mesh': 'coarse'}, "mesh='coarse' must be one of full, window"),
    ({'window_spans': 2}, 'window_spans'),
    ({'window_spans': 4.5}, 'window_spans=4.5 must be a whole number of spans in [3, 400]'),
])
def test_mesh_fields_are_one_line_errors(changes, message):
    with pytest.raises(PantoInputError, match=message.replace('[', r'\[').replace(']', r'\]').replace('.', r'\.')):
        PlantScenario(**changes)


def test_the_default_mesh_is_the_full_line():
    assert PlantScenario().mesh == 'full'


def test_the_middle_section_builds_its_contact_elements_once_with_the_same_results(beijing_tianjin, dsa380):
    # From its second slide on the window's middle section rides a span whose contact elements it has
    # built (contact.ContactSolver.keep_elements); the former two-batch cache rebuilt them every span.
    # Both give the same forces and state bit for bit: each pass builds the same batches.
    span = beijing_tianjin.span_m
    scenario = PlantScenario(speed_kmh=360.0, spans=20, mesh='window', window_spans=6)
    plants = [Plant(beijing_tianjin, dsa380, scenario, start_position_m=8.9 * span) for _ in range(2)]
    builds = [[], []]
    for plant, built in zip(plants, builds):
        middle = plant.section(plant.first_span_at(9.5 * span)).contact
        assert plant.section(plant.first_span_at(9.5 * span)).open_ends == (True, True)
        build = middle._build_elements

        def counted(first, build=build, built=built):
            built.append(first)
            return build(first)
        middle._build_elements = counted
    plants[1].section(plants[1].first_span_at(9.5 * span)).contact._element_cache_size = 2 * ELEMENT_BATCH
    runs = []
    for plant, built in zip(plants, builds):
        state, forces, slides = plant.initial_state(), [], []
        for _ in range(int(3.0 * span / plant.speed / plant.dt)):      # 3 spans: three slides
            first = state.first_span
            state, outputs = plant.step(state, 0.0)
            forces.append(outputs.contact_force_N)
            if state.first_span != first:
                slides.append(len(built))
        runs.append((np.array(forces), state))
        assert len(slides) == 3
        built_after_second_slide = len(built) - slides[1]
        if plant is plants[0]:
            assert built_after_second_slide == 0
        else:
            assert built_after_second_slide >= 96 // ELEMENT_BATCH - 1     # a span of 96 elements, batches of 8
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1].y, runs[1][1].y)
