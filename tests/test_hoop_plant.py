"""The hybrid double-hoop plant against closed forms, and its transitions, ports and input checks."""

import math

import numpy as np
import pytest

from drake_hoop.app.io import save_npz
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput
from scipy.optimize import brentq

from drake_hoop.hoop import HoopParams
from drake_hoop.hoop import Hoop, HoopPlant, Mode, rolling_coefficients, simulate_hoop
from drake_hoop.hoop.model.dynamics import leave_guard
from drake_hoop.hybrid import simulate_hybrid

PARAMS = HoopParams()
OUTER = rolling_coefficients(PARAMS, Hoop.OUTER)
INNER = rolling_coefficients(PARAMS, Hoop.INNER)


def first_landing(p0, v0, g):
    """Earliest time at which the parabola p0 + v0 t + (g t^2 / 2, 0) meets a hoop's rolling circle."""
    def radius(t):
        return math.hypot(p0[0] + v0[0] * t + 0.5 * g * t * t, p0[1] + v0[1] * t)

    grid = np.linspace(1e-6, 1.0, 20001)
    r = np.array([radius(t) for t in grid])
    hit_outer = np.nonzero(r >= OUTER.rho)[0]
    hit_inner = np.nonzero(r <= INNER.rho)[0]
    candidates = []
    if hit_outer.size:
        k = hit_outer[0]
        candidates.append((brentq(lambda t: radius(t) - OUTER.rho, grid[k - 1], grid[k],
                                  xtol=1e-14), Mode.OUTER))
    if hit_inner.size:
        k = hit_inner[0]
        candidates.append((brentq(lambda t: radius(t) - INNER.rho, grid[k - 1], grid[k],
                                  xtol=1e-14), Mode.INNER))
    return min(candidates)


@pytest.mark.parametrize("psi0, psi_dot0", [(2.0, 0.0), (2.6, 3.0), (-2.3, 0.5), (3.0, -4.0)])
def test_drop_lands_where_the_parabola_meets_the_circle(psi0, psi_dot0):
    # Each start is unsupported (release guard > 0), so the ball takes off at t = 0.
    assert leave_guard(psi0, psi_dot0, OUTER) > 0
    rho = OUTER.rho
    p0 = (rho * math.cos(psi0), rho * math.sin(psi0))
    v0 = (-rho * math.sin(psi0) * psi_dot0, rho * math.cos(psi0) * psi_dot0)
    t_land, mode_land = first_landing(p0, v0, PARAMS.g)
    tr = simulate_hoop([0, 0, psi0, psi_dot0], t_final=t_land + 0.02)
    assert tr.events[0] == (0.0, Mode.OUTER, Mode.FREE)
    t_event, from_mode, to_mode = tr.events[1]
    assert (from_mode, to_mode) == (Mode.FREE, mode_land)
    assert abs(t_event - t_land) < 1e-6


def test_small_oscillations_have_the_linearised_period():
    params = PARAMS.replace(b=0.0)
    c = rolling_coefficients(params, Hoop.OUTER)
    period = 2 * math.pi * math.sqrt(c.a / c.c)  # (7) linearised: a psi_ddot + c psi = 0
    tr = simulate_hoop([0, 0, 0.01, 0.0], t_final=3.2 * period, params=params)
    psi = tr.column("psi")
    up = np.nonzero((psi[:-1] < 0) & (psi[1:] >= 0))[0]
    # Linear interpolation of the upward zero crossings.
    crossings = tr.t[up] - psi[up] * (tr.t[up + 1] - tr.t[up]) / (psi[up + 1] - psi[up])
    measured = np.diff(crossings)
    assert len(measured) >= 2
    np.testing.assert_allclose(measured, period, rtol=1e-4)
    assert not tr.events


@pytest.mark.parametrize("mode, x0", [(Mode.OUTER, [0, 0, 1.0, 0.0]),
                                      (Mode.OUTER, [0, 0, 0.0, 9.0]),
                                      (Mode.INNER, [0, 0, math.pi - 0.2, 0.0])])
def test_energy_is_conserved_while_rolling_without_friction(mode, x0):
    params = PARAMS.replace(b=0.0)
    c = rolling_coefficients(params, mode.hoop)
    tr = simulate_hoop(x0, mode=mode, t_final=1.0, params=params)
    rolling = (tr.mode == mode) & (tr.j == 0)
    assert rolling.sum() > 50
    psi, psi_dot = tr.column("psi")[rolling], tr.column("psi_dot")[rolling]
    energy = 0.5 * c.a * psi_dot**2 - c.c * np.cos(psi)  # (3)-(4) with theta_dot = 0
    assert np.max(np.abs(energy - energy[0])) / c.c < 1e-8


def guard_at(mode, state):
    """The guard of the transition leaving ``mode``, and its scale, at an 8-vector output."""
    psi, psi_dot, r = state[2], state[3], state[4]
    if mode is Mode.FREE:
        gaps = [abs(r - OUTER.rho), abs(r - INNER.rho)]
        return min(gaps), OUTER.rho
    return leave_guard(psi, psi_dot, OUTER if mode is Mode.OUTER else INNER), PARAMS.g


@pytest.mark.parametrize(
    "name, x0, mode, t_final, expected",
    [
        ("outer release S1->S2", [0, 0, 0.0, 12.0], Mode.OUTER, 0.3, [Mode.OUTER, Mode.FREE, Mode.OUTER]),
        ("outer touchdown S2->S1", [0, 0, math.pi / 2, 0, 0.07, 0, 0, 0], Mode.FREE, 0.3,
         [Mode.FREE, Mode.OUTER]),
        ("inner touchdown S2->S3", [0, 0, math.pi, 0, 0.07, 0, 0, 0], Mode.FREE, 0.1,
         [Mode.FREE, Mode.INNER]),
        ("inner release S3->S2", [0, 0, math.pi - 0.3, 0.0], Mode.INNER, 0.3,
         [Mode.INNER, Mode.FREE, Mode.OUTER]),
    ],
)
def test_each_transition_from_a_hand_built_state(name, x0, mode, t_final, expected):
    tr = simulate_hoop(x0, mode=mode, t_final=t_final)
    sequence = [Mode(tr.events[0][1])] + [Mode(b) for _, _, b in tr.events]
    assert sequence[: len(expected)] == expected, name
    # The mode samples agree with the events, and j counts them.
    assert tr.j[-1] == len(tr.events)
    assert np.all(np.diff(tr.j) >= 0) and np.all(np.diff(tr.t) >= 0)
    for k, (t_event, from_mode, to_mode) in enumerate(tr.events):
        before = np.nonzero((tr.t == t_event) & (tr.j == k))[0]
        after = np.nonzero((tr.t == t_event) & (tr.j == k + 1))[0]
        assert before.size == 1 and after.size == 1
        assert tr.mode[before[0]] == from_mode and tr.mode[after[0]] == to_mode
        value, scale = guard_at(Mode(from_mode), tr.state[before[0]])
        assert abs(value) < 1e-6 * scale


def test_samples_are_dense_and_the_record_round_trips(tmp_path):
    tr = simulate_hoop([0, 0, 2.6, 3.0], t_final=0.5)
    assert np.max(np.diff(tr.t)) <= 1e-3 + 1e-12
    save_npz(tmp_path / "drop.npz", **tr.arrays())
    back = type(tr).load_npz(tmp_path / "drop.npz")
    np.testing.assert_array_equal(back.state, tr.state)
    assert back.events == tr.events and back.state_names == tr.state_names


def test_a_resting_ball_stays_at_the_bottom():
    tr = simulate_hoop([0, 0, 0, 0], t_final=0.5)
    assert not tr.events
    assert np.max(np.abs(tr.column("psi"))) == 0.0


def test_hoop_acceleration_drags_the_ball_along():
    # Spinning the hoop up from rest rolls the ball forward: e_o > 0 in (7).
    tr = simulate_hoop([0, 0, 0, 0], u=5.0, t_final=0.2)
    assert tr.column("theta_dot")[-1] == pytest.approx(1.0, rel=1e-9)
    assert tr.column("psi")[-1] > 0


def test_plant_in_a_diagram_with_a_source_and_a_logger():
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant())
    source = builder.AddSystem(ConstantVectorSource([20.0]))
    builder.Connect(source.get_output_port(0), plant.GetInputPort("hoop_acceleration"))
    logger = LogVectorOutput(plant.GetOutputPort("state"), builder)
    mode_logger = LogVectorOutput(plant.GetOutputPort("mode"), builder)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), [0, 0, 0.5, 0.0])
    record = simulate_hybrid(diagram, plant, 0.5, context=context)
    log = logger.FindLog(context)
    assert log.data().shape[0] == 8 and log.sample_times().size > 10
    np.testing.assert_allclose(log.data()[1, -1], 20.0 * log.sample_times()[-1], rtol=1e-9)
    assert set(mode_logger.FindLog(context).data()[0]) <= {1.0, 2.0, 3.0}
    assert record.t[-1] == pytest.approx(0.5)


def test_outputs_do_not_depend_on_the_input():
    plant = HoopPlant()
    for name in ("state", "mode", "continuous_state"):
        port = plant.GetOutputPort(name)
        assert not plant.HasDirectFeedthrough(0, port.get_index())


@pytest.mark.parametrize("name", ["state", "continuous_state"])
def test_outputs_follow_a_state_written_back_after_a_rejected_step(name):
    """A rejected step writes its initial state back through the live state vector (no cache
    notification) and then resets the time: the outputs the controllers read must follow."""
    plant = HoopPlant()
    context = plant.CreateDefaultContext()
    port = plant.GetOutputPort(name)
    state = context.get_mutable_continuous_state_vector()
    state.SetFromVector(np.full(10, 0.1))
    context.SetTime(0.5)
    assert port.Eval(context)[0] == pytest.approx(0.1)
    state.SetFromVector(np.full(10, 0.2))
    context.SetTime(0.0)
    assert port.Eval(context)[0] == pytest.approx(0.2)


@pytest.mark.parametrize(
    "field, value, rule",
    [("Ro", -1.0, "> 0"), ("Ri", 0.0, "> 0"), ("Rb", float("nan"), "finite"), ("I", float("inf"), "finite"),
     ("m", -0.1, "> 0"), ("b", -1e-6, ">= 0"), ("g", 0.0, "> 0"), ("Ro", 0.05, "fit between"),
     ("Rb", 0.05, "fit between"), ("m", "heavy", "number")],
)
def test_params_reject_bad_values(field, value, rule):
    with pytest.raises(ValueError) as err:
        HoopParams(**{field: value})
    assert rule in str(err.value)
    assert field in str(err.value)


def test_params_ball_must_be_smaller_than_inner_hoop():
    with pytest.raises(ValueError, match="Rb < Ri"):
        HoopParams(Ro=0.2, Ri=0.01, Rb=0.02)


def test_params_allow_zero_friction_and_keep_table_1():
    assert HoopParams(b=0.0).b == 0.0
    p = HoopParams()
    assert (p.Ro, p.Ri, p.Rb, p.I, p.m, p.b, p.g) == (0.0958, 0.0438, 0.0077, 1.28e-6, 0.032, 1.4e-6, 9.81)


@pytest.mark.parametrize("hoop", list(Hoop))
def test_rolling_coefficients_match_the_paper(hoop):
    p = PARAMS
    c = rolling_coefficients(p, hoop)
    if hoop is Hoop.OUTER:  # (8a)-(8e) as corrected in docs/modelling.md, "Rolling dynamics"
        ratio, rho, e = p.Ro / p.Rb, p.Ro - p.Rb, p.I * (p.Ro / p.Rb) * (p.Ro / p.Rb + 1)
    else:  # (12a)-(12e)
        ratio, rho, e = p.Ri / p.Rb, p.Ri + p.Rb, p.I * (p.Ri / p.Rb) * (p.Ri / p.Rb - 1)
    assert c.a == pytest.approx(p.m * rho**2 + p.I * ratio**2)
    assert c.b == pytest.approx(p.b * ratio**2) and c.d == -c.b
    assert c.c == pytest.approx(p.m * p.g * rho)
    assert c.e == pytest.approx(e)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(x0=[0, 0, 0]), "x0 must have 4 entries"),
        (dict(x0=[0, 0, float("nan"), 0]), "x0 must be finite"),
        (dict(x0=[0, 0, 0, 0], mode=7), "unknown mode 7"),
        (dict(x0=[0, 0, 0, 0], mode="sideways"), "unknown mode 'sideways'"),
        (dict(x0=[0, 0, 0, 0], t_final=-1.0), "t_final must be finite and >= 0"),
        (dict(x0=[0, 0, 0, 0], mode=Mode.FREE), "x0 must have 8 entries"),
        (dict(x0=[0, 0, 0, 0], u=float("nan")), "u must be finite"),
        (dict(x0=[0, 0, 0, 0], u=lambda t: float("nan"), t_final=0.01), "input function returned"),
    ],
)
def test_simulate_hoop_rejects_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        simulate_hoop(**kwargs)


@pytest.mark.parametrize("hoop", list(Hoop))
@pytest.mark.parametrize("theta_dot, psi_dot", [(0.0, 2.0), (3.0, -1.5), (-4.0, 0.0)])
def test_zero_length_flight(hoop, theta_dot, psi_dot):
    """docs/modelling.md, "Resets": the paper's touchdown is not the identity for a zero-length flight; no-slip is."""
    from drake_hoop.hoop.model.dynamics import takeoff, touchdown_psi_dot, touchdown_psi_dot_no_slip

    c = rolling_coefficients(PARAMS, hoop)
    px, py, vx, vy, _, phi_dot = takeoff([0.0, theta_dot, 0.4, psi_dot], c)
    flight_rate = (px * vy - py * vx) / (px**2 + py**2)
    assert flight_rate == pytest.approx(psi_dot)
    no_slip = touchdown_psi_dot_no_slip(flight_rate, theta_dot, phi_dot, c)
    paper = touchdown_psi_dot(flight_rate, theta_dot, phi_dot, c)
    assert no_slip == pytest.approx(psi_dot, abs=1e-12)
    # The paper adds the spin-implied rate to the flight rate: 2 psi_dot - s theta_dot / k.
    assert paper == pytest.approx(2 * psi_dot - c.side * theta_dot / c.k)


def test_touchdown_model_is_selectable_and_validated():
    x0 = [0, 0, math.pi, 0, 0.07, 0, 0, 5.0]  # falls onto the top of the inner hoop, spinning
    paper = simulate_hoop(x0, mode=Mode.FREE, t_final=0.1)
    no_slip = simulate_hoop(x0, mode=Mode.FREE, t_final=0.1, touchdown="no_slip")
    after = [tr.column("psi_dot")[np.nonzero(tr.j == 1)[0][0]] for tr in (paper, no_slip)]
    assert after[0] != pytest.approx(after[1])
    with pytest.raises(ValueError, match="touchdown must be one of"):
        HoopPlant(touchdown="sticky")


DROPS = [(2.0, 0.0), (2.6, 3.0), (-2.3, 0.5), (3.0, -4.0)]


@pytest.mark.parametrize("psi0, psi_dot0", DROPS)
@pytest.mark.parametrize("options", [dict(), dict(record="events"), dict(sample_period=0.02)])
def test_drop_events_and_end_match_a_run_at_accuracy_1e_10(psi0, psi_dot0, options):
    """Event times within 1e-6 s and the final state within 1e-5 of the accuracy-1e-10 run.

    0.3 s: the take-off, the landing and what follows it (after many bounces the motion is
    chaotic and nanosecond differences in the event times grow)."""
    x0 = [0, 0, psi0, psi_dot0]
    reference = simulate_hoop(x0, t_final=0.3, accuracy=1e-10)
    tr = simulate_hoop(x0, t_final=0.3, **options)
    assert [e[1:] for e in tr.events] == [e[1:] for e in reference.events]
    np.testing.assert_allclose([e[0] for e in tr.events], [e[0] for e in reference.events],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr.state[-1], reference.state[-1], rtol=0, atol=1e-5)
    assert tr.t[-1] == reference.t[-1] == pytest.approx(0.3)


@pytest.mark.parametrize("t_final", [0.5, 3.0])
def test_events_record_does_not_grow_with_the_run(t_final):
    tr = simulate_hoop([0, 0, 0.3, 0.0], t_final=t_final, record="events")
    assert not tr.events and len(tr) == 2  # the start and the end only
    full = simulate_hoop([0, 0, 0.3, 0.0], t_final=t_final)
    np.testing.assert_allclose(tr.state[-1], full.state[-1], rtol=0, atol=1e-12)


def test_a_runaway_input_stops_at_the_step_budget():
    tr = simulate_hoop([0, 0, 2.6, 3.0], u=1000.0, t_final=60.0, max_steps=300, record="events")
    assert tr.termination is not None and "max_steps = 300" in tr.termination
    assert tr.t[-1] < 60.0


@pytest.mark.parametrize("hoop", list(Hoop))
@pytest.mark.parametrize("x, u", [([0.1, -2.0, 2.5, 7.0], 60.0), ([3.0, 4.0, -1.0, 0.0], -20.0)])
def test_plant_flow_is_the_planner_flow(hoop, x, u):
    """The plant's inlined rolling flow equals `rolling_derivatives` (what the planner uses)."""
    from drake_hoop.hoop.model.dynamics import rolling_derivatives

    plant = HoopPlant()
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [u])
    plant.set_initial_state(context, x, Mode.OUTER if hoop is Hoop.OUTER else Mode.INNER)
    derivatives = plant.EvalTimeDerivatives(context).CopyToVector()
    c = rolling_coefficients(PARAMS, hoop)
    np.testing.assert_allclose(derivatives[:4], rolling_derivatives(np.array(x), u, c),
                               rtol=1e-14, atol=1e-12)
    assert np.all(derivatives[4:] == 0.0)


@pytest.mark.parametrize("mode, x0", [(Mode.OUTER, [0.2, 1.0, 0.4, -2.0]),
                                      (Mode.INNER, [0.2, 1.0, 2.9, 1.5]),
                                      (Mode.FREE, [0.2, 1.0, 1.0, 3.0, 0.07, 0.4, 0.3, 2.0])])
def test_vectorised_record_equals_the_state_output(mode, x0):
    plant = HoopPlant()
    context = plant.CreateDefaultContext()
    plant.set_initial_state(context, x0, mode)
    states = np.array([context.get_continuous_state_vector().CopyToVector()] * 2)
    rows = plant.recorded_vectors(context, [0.0, 0.0], states)
    np.testing.assert_allclose(rows, [plant.GetOutputPort("state").Eval(context)] * 2,
                               rtol=1e-15, atol=1e-15)


FLIGHTS = [([0, 1.0, 2.6, 3.0, 0.088, 0.0, 1.0, 2.0], Mode.INNER),  # lands on the inner hoop
           ([0, -2.0, 0.3, 1.0, 0.06, 0.5, 0.0, 0.0], Mode.OUTER)]


@pytest.mark.parametrize("x0, landing", FLIGHTS)
def test_predicted_touchdown_is_the_simulated_one(x0, landing):
    """Free fall: `time_to_event` from the start is the witness's touchdown time (closed-form
    flight (9), to the isolation tolerance)."""
    plant = HoopPlant()
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [0.0])
    plant.set_initial_state(context, x0, Mode.FREE)
    predicted = plant.time_to_event(context)
    tr = simulate_hoop(x0, mode=Mode.FREE, t_final=predicted * 0.999, event_tolerance=1e-12)
    assert not tr.events  # nothing before it
    tr = simulate_hoop(x0, mode=Mode.FREE, t_final=predicted + 0.01, event_tolerance=1e-12)
    assert [e[1:] for e in tr.events][:1] == [(Mode.FREE, landing)]
    assert tr.events[0][0] == pytest.approx(predicted, abs=1e-11)


@pytest.mark.parametrize("x0", [[0, 0, 2.6, 3.0], [0, 0, 0.0, 16.0]])
def test_controllers_selector_is_the_state_output_in_every_mode(x0):
    """``rolling_state`` (of ``continuous_state`` and ``mode``, no Python) equals the ``state``
    output's first four entries along a drop through all three modes."""
    from drake_hoop.hoop.control.loops import add_plant_and_selector

    builder = DiagramBuilder()
    plant, selector = add_plant_and_selector(builder, PARAMS)
    source = builder.AddSystem(ConstantVectorSource([4.0]))
    builder.Connect(source.get_output_port(0), plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0)
    record = simulate_hybrid(diagram, plant, 0.4, context=context,
                             signals={"x": selector.get_output_port(0),
                                      "state": plant.GetOutputPort("state")})
    assert set(record.mode) == {Mode.OUTER, Mode.FREE, Mode.INNER}
    np.testing.assert_allclose(record.signals["x"], record.signals["state"][:, :4], rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("mode", [Mode.OUTER, Mode.INNER])
@pytest.mark.parametrize("x, expected", [([0.0, 0.0, 0.0, 0.0], "inf"),  # held at the bottom
                                         ([0.0, 0.0, 2.0, 0.0], "inf")])  # at rest: no rate
def test_rolling_prediction_is_inf_without_a_coming_release(mode, x, expected):
    """A release guard that is not rising (or already non-negative) predicts no crossing."""
    plant = HoopPlant()
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [0.0])
    plant.set_initial_state(context, x, mode)
    assert plant.time_to_event(context) == math.inf


@pytest.mark.parametrize("psi_dot0", [14.0, -16.0, 18.0])
def test_rolling_prediction_converges_on_the_release(psi_dot0):
    """A Newton step on gamma_1: its error is second order in the distance d to the release
    (relative error below 10 d / s, from about 5 ms and about 1 ms before it)."""
    reference = simulate_hoop([0, 0, 0.0, psi_dot0], t_final=0.2, accuracy=1e-10)
    t_release = [t for t, a, b in reference.events if a == Mode.OUTER][0]
    for ahead in (5e-3, 5e-4):
        k = np.flatnonzero((reference.t <= t_release - ahead) & (reference.mode == Mode.OUTER))[-1]
        plant = HoopPlant()
        context = plant.CreateDefaultContext()
        plant.get_input_port(0).FixValue(context, [0.0])
        plant.set_initial_state(context, reference.state[k, :4], Mode.OUTER)
        distance = t_release - reference.t[k]
        assert plant.time_to_event(context) == pytest.approx(distance, rel=10.0 * distance)
