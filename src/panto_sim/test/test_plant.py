"""The coupled plant against analytic solutions, conservation laws and its own refinements."""
import numpy as np
import pytest
import scipy.optimize
import scipy.sparse.linalg

from panto_msgs_py.errors import PantoInputError
from panto_sim import contact
from panto_sim.contact import ContactSolver
from panto_sim.offline import simulate
from panto_sim.params import PlantScenario, WireParameters
from panto_sim.plant import Plant, PlantDivergedError


def _undamped(line):
    return line.replace(damping_ratio=0.0)


def test_wave_travels_along_the_contact_wire_at_sqrt_T_over_rho(beijing_tianjin, dsa380):
    # A Gaussian bump on a lone, undamped, bending-free contact wire splits into two pulses moving at
    # c = sqrt(T / rho) (d'Alembert). The peak is located by a parabola through the three largest
    # nodal values (0.5 m nodes, error << 1 %); Newmark's period error at these wavelengths is ~1e-4.
    line = _undamped(beijing_tianjin).replace(
        dropper_stiffness_N_per_m=1e-6, steady_arm_stiffness_N_per_m=0.0, steady_arm_mass_kg=0.0,
        dropper_contact_clamp_mass_kg=0.0,
        contact_wire=WireParameters(27000.0, 1.083, 0.0, 0.0))
    plant = Plant(line, dsa380, PlantScenario(speed_kmh=10.0, spans=12, dt_s=5e-4))
    catenary = plant.catenary
    node_x = catenary.mesh.node_x
    cw_w = catenary.reduced_index[4 * np.arange(len(node_x))]
    cw_theta = catenary.reduced_index[4 * np.arange(len(node_x)) + 1]
    centre, width, height = 300.0, 3.0, 0.01
    start = plant.initial_state()
    y = start.y.copy()
    n = catenary.dof_count
    y[:n] = 0.0
    bump = height * np.exp(-((node_x - centre) / width) ** 2)
    slope = -2.0 * (node_x - centre) / width ** 2 * bump
    y[cw_w[cw_w >= 0]] = bump[cw_w >= 0]
    y[cw_theta] = slope
    state = start._replace(y=y)
    steps = 1000
    for _ in range(steps):
        state, _ = plant.step(state, 0.0)
    w = np.where(cw_w >= 0, state.u[np.maximum(cw_w, 0)], 0.0)
    right = np.flatnonzero(node_x > centre + 20)
    i = right[np.argmax(w[right])]
    a, b, c = w[i - 1], w[i], w[i + 1]
    peak = node_x[i] + 0.5 * (a - c) / (a - 2 * b + c) * (node_x[i + 1] - node_x[i])
    speed = (peak - centre) / (steps * plant.dt)
    assert speed == pytest.approx(np.sqrt(27000.0 / 1.083), rel=2e-3)
    assert b == pytest.approx(height / 2, rel=0.02)       # each half carries half the bump


def _run_energy(plant, steps, kick):
    state = plant.initial_state()
    state = state._replace(qd=state.qd + kick)
    outputs = plant.initial_outputs(state)
    catenary = plant.catenary
    cw, mw = catenary.dropper_cw, catenary.dropper_mw
    kd, tension0 = plant.kd, plant.dropper_tension0
    M, K = catenary.M, catenary.K
    Mp, Kp = plant.pantograph.mass_matrix(), plant.pantograph.stiffness_matrix()

    def energy(state, outputs):
        u, v, q, qd = state.u, state.v, state.q, state.qd
        kinetic = 0.5 * v @ (M @ v) + 0.5 * qd @ Mp @ qd
        strain = 0.5 * u @ (K @ u) + 0.5 * q @ Kp @ q
        # A slack dropper stores only what the linear spring stores up to the slack point.
        stretch = u[mw] - u[cw]
        slack_point = -tension0 / kd
        beyond = np.minimum(stretch - slack_point, 0.0)
        strain -= 0.5 * kd * beyond @ beyond
        contact = 0.5 * outputs.contact_force_N ** 2 / plant.kc
        return kinetic + strain + contact - plant.uplift_force_N * q[0]

    energies = [energy(state, outputs)]
    power = [-outputs.contact_force_N * plant.speed * outputs.wire_slope]
    for _ in range(steps):
        state, outputs = plant.step(state, 0.0)
        energies.append(energy(state, outputs))
        power.append(-outputs.contact_force_N * plant.speed * outputs.wire_slope)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (np.array(power[1:]) + np.array(power[:-1])) * plant.dt)])
    return np.array(energies), work


def test_energy_balance_without_damping(beijing_tianjin, dsa380):
    # Undamped: the change of total mechanical energy (catenary + pantograph + contact spring, with
    # the uplift's potential) equals the work the moving contact point does, -F v dH/dx, integrated
    # by the trapezoidal rule. Newmark's average-acceleration rule conserves energy exactly for the
    # linear part; the moving load and the unilateral springs leave an O(dt^2) residual.
    plant = Plant(_undamped(beijing_tianjin), dsa380.__class__(**{**dsa380.__dict__, 'dampings_Ns_per_m': (0.0, 0.0, 0.0)}),
                  PlantScenario(speed_kmh=120.0, spans=4, dt_s=5e-4))
    energies, work = _run_energy(plant, 3000, kick=np.array([0.3, 0.2, 0.1]))
    scale = np.ptp(energies)
    assert scale > 0.1                                   # the test moves real energy around (J)
    np.testing.assert_allclose(energies - energies[0], work, atol=2e-3 * scale)


def test_impulse_balance_of_the_pantograph_is_exact(beijing_tianjin, dsa380):
    # Newmark with gamma = 1/2 integrates M q'' = f by the trapezoidal rule, so the pantograph's total
    # momentum change equals the trapezoidal impulse of the external forces to round-off.
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=300.0, spans=4))
    result = simulate(plant, steps=2000, control_loop=_Sine(40.0, 2.0, plant.dt))
    masses = np.asarray(dsa380.masses_kg)
    momentum = result.pantograph_velocity_m_per_s @ masses
    q3 = result.pantograph_displacement_m[:, -1]
    v3 = result.pantograph_velocity_m_per_s[:, -1]
    k3, c3 = dsa380.stiffnesses_N_per_m[-1], dsa380.dampings_Ns_per_m[-1]
    force = -(result.contact_force_N - result.uplift_force_N) - k3 * q3 - c3 * v3
    # The force applied over [t_k, t_k+1] acts at t_k+1 in the implicit step.
    force[1:] += result.applied_force_N[1:]
    impulse = np.cumsum(0.5 * (force[1:] + force[:-1]) * plant.dt)
    np.testing.assert_allclose(momentum[1:] - momentum[0], impulse, atol=1e-9 * np.abs(impulse).max() + 1e-12)


class _Sine:
    def __init__(self, amplitude, frequency, dt):
        self.amplitude, self.frequency, self.dt, self.k = amplitude, frequency, dt, 0

    def command(self, outputs):
        return self.amplitude * np.sin(2 * np.pi * self.frequency * outputs.time_s)


def test_windowed_influence_columns_equal_full_solves(beijing_tianjin, dsa380):
    scenario = PlantScenario(speed_kmh=360.0, spans=4)
    windowed = Plant(beijing_tianjin, dsa380, scenario)
    full = Plant(beijing_tianjin, dsa380, scenario)
    # Every "window" is the whole line; a fresh solver, as the plant cached its first elements when built.
    full.catenary_newmark.factor.window = full.catenary.dof_count
    full.section(0).contact = ContactSolver(full.catenary, full.catenary_newmark.factor, full.kc, full.kd)
    a = simulate(windowed, steps=1500)
    b = simulate(full, steps=1500)
    np.testing.assert_allclose(a.contact_force_N, b.contact_force_N, rtol=0, atol=1e-9)


def _rigid_wire_loss_share(half_amplitude_m, mean_force_N, contact_stiffness_N_per_m):
    """Share of time without contact for a collector on a straight path under y = h (1 - cos theta).

    The collector sits d above the troughs; contact where y < d, i.e. |theta| < theta0 with
    h (1 - cos theta0) = d. The mean force is k_c times the mean penetration,
    (d theta0 - h (theta0 - sin theta0)) / pi, and equals the uplift (impulse balance).
    """
    def mean_penetration(d):
        theta0 = np.arccos(1.0 - d / half_amplitude_m)
        return (d * theta0 - half_amplitude_m * (theta0 - np.sin(theta0))) / np.pi
    d = scipy.optimize.brentq(lambda d: mean_penetration(d) - mean_force_N / contact_stiffness_N_per_m,
                              1e-9, 2.0 * half_amplitude_m)
    return 1.0 - np.arccos(1.0 - d / half_amplitude_m) / np.pi


def test_dropper_slackening_and_loss_of_contact_are_detected(beijing_tianjin, dsa380):
    # A 30 mm, 3 m unevenness (Eq. 26: y = 15 mm (1 - cos(2 pi x / 3 m))) at 360 km/h throws the
    # collector off the wire: the force is then exactly zero (unilateral contact), and droppers near
    # the pantograph go slack.
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=360.0, spans=4, unevenness_amplitude_m=0.03,
                                                         unevenness_wavelength_m=3.0))
    state = plant.initial_state()
    forces, slack = [], []
    for _ in range(1500):
        state, outputs = plant.step(state, 0.0)
        forces.append(outputs.contact_force_N)
        slack.append(outputs.slack_droppers)
    forces = np.array(forces)
    # How much contact is lost: at 33 Hz the wire's troughs pass faster than the 7.12 kg collector
    # can follow (their acceleration 15 mm * (2 pi 33 Hz)^2 = 660 m/s^2; the force pulses move the
    # collector by ~F / (m1 w^2) = 0.5 mm), so it runs nearly straight and touches near the troughs
    # only: with k_c = 50 kN/m and mean force = uplift = 150.9 N that is 58.2 % without contact.
    # The wire is not rigid (its point impedance 2 sqrt(T rho) w = 71 kN/m is of the order of k_c)
    # and the span's sag shifts the troughs: 6 points of tolerance (measured 60.7 %). A profile off by
    # a factor 2 in amplitude (A instead of A/2: model 67.6 %) measures 69.1 %; no unevenness 0 %.
    expected = _rigid_wire_loss_share(0.015, plant.uplift_force_N, plant.kc)
    assert expected == pytest.approx(0.582, abs=1e-3)
    assert np.mean(forces == 0.0) == pytest.approx(expected, abs=0.06)
    assert forces.min() == 0.0 and np.all(forces >= 0.0)
    assert max(slack) >= 1


def test_mean_contact_force_equals_uplift(beijing_tianjin, dsa380):
    # Time-averaged Newton's law for the whole pantograph: mean contact force = uplift, up to the
    # roof spring k3 = 0.1 N/m times the mean displacement and the end-point momentum (< 1 N here).
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=280.0, spans=6))
    result = simulate(plant)
    assert result.contact_force_N.mean() == pytest.approx(plant.uplift_force_N, abs=1.0)


def test_runs_are_deterministic(beijing_tianjin, dsa380):
    scenario = PlantScenario(speed_kmh=320.0, spans=3)
    a = simulate(Plant(beijing_tianjin, dsa380, scenario), steps=500)
    b = simulate(Plant(beijing_tianjin, dsa380, scenario), steps=500)
    assert np.array_equal(a.contact_force_N, b.contact_force_N)


def test_refining_dt_and_element_length_changes_sigma_by_less_than_half_a_percent(beijing_tianjin, dsa380):
    def sigma(**changes):
        scenario = PlantScenario(speed_kmh=320.0, spans=6).replace(**changes)
        return simulate(Plant(beijing_tianjin, dsa380, scenario)).statistics()['std_N']
    base = sigma()
    assert abs(sigma(dt_s=5e-4) / base - 1) < 5e-3
    assert abs(sigma(element_length_m=0.25) / base - 1) < 5e-3


def test_non_finite_actuator_force_is_refused(beijing_tianjin, dsa380):
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(spans=3))
    with pytest.raises(PantoInputError, match='not finite'):
        plant.step(plant.initial_state(), float('nan'))


def test_scenario_bounds_are_one_line_errors():
    with pytest.raises(PantoInputError, match=r'^speed=900 km/h is outside the allowed range \[1, 500\] km/h$'):
        PlantScenario(speed_kmh=900.0)
    with pytest.raises(PantoInputError, match=r'^spans=2 is outside the allowed range \[3, 400\]$'):
        PlantScenario(spans=2)
    with pytest.raises(PantoInputError, match='unevenness wavelength must be > 0'):
        PlantScenario(unevenness_amplitude_m=0.01)


def test_initial_state_writes_nothing_on_the_plant(beijing_tianjin, dsa380):
    # The plant holds parameters and caches; the state is passed in. A plant that never made an
    # initial state steps one made by another plant exactly as the plant that made it does.
    scenario = PlantScenario(speed_kmh=300.0, spans=3)
    maker, stepper = Plant(beijing_tianjin, dsa380, scenario), Plant(beijing_tianjin, dsa380, scenario)
    before = dict(vars(maker))
    state = maker.initial_state()
    assert vars(maker).keys() == before.keys() and all(vars(maker)[key] is value for key, value in before.items())
    (mine, own), (theirs, other) = maker.step(state, 10.0), stepper.step(state, 10.0)
    assert own.contact_force_N == other.contact_force_N and np.array_equal(mine.y, theirs.y)
    assert abs(own.contact_force_N - maker.uplift_force_N) < 0.05 * maker.uplift_force_N


def test_an_active_set_that_does_not_settle_is_a_divergence_naming_the_step(beijing_tianjin, dsa380, monkeypatch):
    # With one iteration allowed, the first step whose contact or slack set changes cannot settle.
    scenario = PlantScenario(speed_kmh=360.0, spans=4, unevenness_amplitude_m=0.03, unevenness_wavelength_m=3.0)
    plant = Plant(beijing_tianjin, dsa380, scenario)
    state = plant.initial_state()
    iterations = []
    for _ in range(1500):
        state, outputs = plant.step(state, 0.0)
        iterations.append(outputs.active_set_iterations)
        if outputs.active_set_iterations > 1:
            break
    first_change = len(iterations)
    assert iterations[-1] > 1 and set(iterations[:-1]) == {1}
    monkeypatch.setattr(contact, 'MAX_ACTIVE_SET_ITERATIONS', 1)
    plant = Plant(beijing_tianjin, dsa380, scenario)      # fresh caches: the same steps, bit for bit
    state = plant.initial_state()
    for _ in range(first_change - 1):
        state, _ = plant.step(state, 0.0)
    with pytest.raises(PlantDivergedError, match=rf'^the plant diverged at step {first_change} '
                                                 rf'\(t = {first_change * 1e-3:.4f} s\): contact/dropper active set '
                                                 rf'did not settle in 1 iterations$'):
        plant.step(state, 0.0)


def _effective_stiffness(plant, section):
    """K + a0 M + a1 C with C = alpha M + beta K (+ the window's end dashpots), from the catenary's own matrices."""
    c = plant.newmark
    alpha, beta = plant.line.rayleigh_coefficients()
    catenary = section.catenary
    damping = alpha * catenary.M + beta * catenary.K
    if catenary.boundary_damping is not None:
        damping = damping + catenary.boundary_damping
    return (catenary.K + c.a0 * catenary.M + c.a1 * damping).tocsc(), damping


@pytest.mark.parametrize('mesh', ['full', 'window'])
def test_free_response_is_the_newmark_step_solved_directly(beijing_tianjin, dsa380, mesh):
    # CatenaryNewmark computes u_free as a predictor plus K_eff^-1 (K Z + C_b Z_b) and solves with the
    # unit-diagonal banded factor; here the textbook right-hand side M (a0 u + a2 v + a3 a) +
    # C (a1 u + a4 v + a5 a) (Bathe 9.2.4) is solved with SuperLU. The window has end dashpots (C_b).
    # A random state (displacement, velocity, acceleration of the sizes a run has) excites every term.
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=320.0, spans=12, mesh=mesh, window_spans=6))
    section = plant.section(3 if mesh == 'window' else 0)
    assert (section.catenary.boundary_damping is not None) == (mesh == 'window')
    c = plant.newmark
    effective, damping = _effective_stiffness(plant, section)
    rng = np.random.default_rng(7)
    n = section.catenary.dof_count
    u, v, a = 0.01 * rng.standard_normal(n), 0.3 * rng.standard_normal(n), 30.0 * rng.standard_normal(n)
    rhs = section.catenary.M @ (c.a0 * u + c.a2 * v + c.a3 * a) + damping @ (c.a1 * u + c.a4 * v + c.a5 * a)
    expected = scipy.sparse.linalg.spsolve(effective, rhs)
    free = np.empty(len(u))
    section.catenary_newmark.free_response(np.concatenate([u, v, a]), free)
    np.testing.assert_allclose(free, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


def test_active_set_solution_satisfies_the_contact_and_slack_equations(beijing_tianjin, dsa380):
    # _solve_active_set eliminates the slack corrections with a cached (I - k_d D_SS)^-1. Whatever it
    # does inside, its F and c must satisfy the definitions, checked with loads solved by SuperLU:
    #   F = k_c (p_free - g_head F - N u_corr),   c_j = T_free_j + k_d (u_corr[MW_j] - u_corr[CW_j]),
    #   u_corr = K_eff^-1 (F N^T + sum_j c_j (e_MW_j - e_CW_j)).
    plant = Plant(beijing_tianjin, dsa380, PlantScenario(speed_kmh=320.0, spans=4))
    section = plant.section(0)
    solver = section.contact
    x = 2.3 * plant.line.span_m
    element, xi, length, element_data = solver.contact_element(x)
    shape = np.array([1 - 3 * xi ** 2 + 2 * xi ** 3, length * (xi - 2 * xi ** 2 + xi ** 3),
                      3 * xi ** 2 - 2 * xi ** 3, length * (xi ** 3 - xi ** 2)]) * element_data.mask
    cw, mw = section.catenary.dropper_cw, section.catenary.dropper_mw
    dropper_x = plant.catenary.mesh.node_x[plant.catenary.mesh.dropper_nodes]
    slack = sorted(np.argsort(np.abs(dropper_x - x))[:2].tolist())           # the two droppers nearest the contact
    tension_free = solver.free_tensions(np.zeros(section.catenary.dof_count)) - 40.0
    head = plant.pantograph_newmark.head_compliance
    compliance = head + float(shape @ element_data.local_columns @ shape)
    penetration_free = 0.004
    force, corrections, wire_shift, _ = solver._solve_active_set(
        True, slack, penetration_free, compliance, shape, tuple(shape.tolist()), element_data, tension_free)
    effective, _ = _effective_stiffness(plant, section)
    load = np.zeros(section.catenary.dof_count)
    np.add.at(load, element_data.safe_dofs, force * shape)
    for j, correction in zip(slack, corrections):
        load[mw[j]] += correction
        load[cw[j]] -= correction
    correction_u = scipy.sparse.linalg.spsolve(effective, load)
    wire = float(shape @ correction_u[element_data.safe_dofs])
    assert force > 0.0 and len(corrections) == 2 and min(abs(c) for c in corrections) > 1.0    # a real coupling
    assert force == pytest.approx(plant.kc * (penetration_free - head * force - wire), rel=1e-9)
    for j, correction in zip(slack, corrections):
        assert correction == pytest.approx(tension_free[j] + plant.kd * (correction_u[mw[j]] - correction_u[cw[j]]),
                                           rel=1e-9)
    assert compliance * force + wire_shift == pytest.approx(head * force + wire, rel=1e-9)


def test_prebuilt_contact_data_gives_the_same_run_bit_for_bit():
    # a paced plant builds every contact element before step 0 (Plant.prebuild_contact): the batches are
    # those the moving pantograph builds, so the trace is the lazily built one exactly
    from panto_msgs_py.pantograph import load_pantograph
    from panto_sim.params import PlantScenario, load_line
    from panto_sim.plant import Plant
    line, pantograph = load_line('beijing_tianjin'), load_pantograph('dsa380')
    forces = []
    for prebuild in (False, True):
        plant = Plant(line, pantograph, PlantScenario(speed_kmh=320.0, spans=4, dt_s=1e-3, element_length_m=0.5))
        if prebuild:
            built = plant.prebuild_contact(400)
            assert built == plant.catenary.contact_element(plant.contact_position(400))[0] - \
                plant.catenary.contact_element(plant.contact_position(0))[0] + 1 > 16
        state, run = plant.initial_state(), []
        for k in range(400):
            state, out = plant.step(state, 5.0 * np.sin(0.05 * k))
            run.append(out.contact_force_N)
        forces.append(run)
    assert forces[0] == forces[1]
