"""The ideal closed loops of the two tasks: build, run, judge.

The plant is always the hybrid `HoopPlant`, its rolling state [theta, theta_dot, psi, psi_dot]
fed back with full state and no delay; runs go through `simulate_hybrid`. Task 1 (the loop):
`build_loop_diagram`, `run_loop`, judged by `judge_loop`. Task 2 (the throw):
`add_throw_controllers`, `build_throw_diagram`, `run_throw`, judged by `judge_throw`.
`run_balance` runs the balancing LQR alone. The rig loop (`drake_hoop.hoop.rig`) reuses the
controllers and the judges.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.symbolic import Expression, MakeVectorVariable, if_then_else, logical_and
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from ...checks import (check_duration, check_finite_number, check_finite_vector,
                       check_instance_or_default, check_positive)
from ...hybrid import HybridTrajectory, simulate_hybrid
from .controllers import (ModeSupervisor, TrajectoryStabilizer, make_balance_controller,
                          make_loop_controller)
from ..model.dynamics import wrap_angle
from .lqr import TvlqrDesign, check_plan
from .sampled_lqr import design_throw_tvlqr
from ..model.params import HoopParams
from ..model.plant import HoopPlant, HoopState, Mode
from ..planning.plans import LOOP_PSI_FINAL

__all__ = [
    "MAX_LOOP_T_FINAL",
    "build_loop_diagram",
    "run_loop",
    "loop_summary",
    "judge_loop",
    "add_throw_controllers",
    "build_throw_diagram",
    "run_throw",
    "throw_summary",
    "balance_outcome",
    "judge_throw",
    "run_balance",
    "IDEAL_SIMULATION",
    "LOOP_SIMULATION",
    "THROW_SIMULATION",
    "throw_simulation",
]

#: `simulate_hybrid` settings of the ideal loops: the fifth-order Runge-Kutta step, free (the
#: controllers are smooth between the knots of u*, the hand-over and the mode switches, where
#: the integrator ends its steps), samples every 5 ms (and at every jump).
#: `benchmarks/bench_sim.py` measures the event-time and final-state differences from runs at
#: tighter accuracy.
IDEAL_SIMULATION = dict(integrator="runge_kutta5", max_step=None, accuracy=1e-8,
                        sample_period=5e-3)
#: Task 1's (`run_loop`): `IDEAL_SIMULATION` at a looser accuracy. The TVLQR then the hold LQR
#: keep the ball on the outer hoop (no jump) and pull the state back to the plan, so the
#: integration error does not grow along the run, while the stiff TVLQR weights (`LOOP_Q`) make
#: the steps short at the other loops' accuracy.
#: Longest closed-loop run of the hoop, s (the tasks last seconds; the rig's drop 60 s at most).
MAX_LOOP_T_FINAL = 60.0
LOOP_SIMULATION = dict(IDEAL_SIMULATION, accuracy=1e-7)
#: Task 2's: the same, with `THROW_RELEASE_ACCURACY` over the last `THROW_RELEASE_WINDOW`
#: seconds of the throw plan. There the TVLQR's gains are high and the release time follows
#: the integration error of psi and psi_dot; the hoop speed at release, the landing reset and
#: the balancing transient carry a release-time error into theta and the spin angle phi (which
#: then stay offset: nothing regulates them). The flight, the landing and the balancing are
#: insensitive to the accuracy.
THROW_SIMULATION = dict(IDEAL_SIMULATION)
THROW_RELEASE_ACCURACY = 1e-9
THROW_RELEASE_WINDOW = 0.7


def throw_simulation(plan) -> dict:
    """`THROW_SIMULATION` with its tight-accuracy window before ``plan``'s release (Tf)."""
    start = max(plan.Tf - THROW_RELEASE_WINDOW, 0.0)
    # The window reaches a little past Tf: a perturbed throw may release somewhat late.
    window = (start, plan.Tf + 0.1 * THROW_RELEASE_WINDOW, THROW_RELEASE_ACCURACY)
    return dict(THROW_SIMULATION, accuracy_windows=(window,))


def add_plant_and_selector(builder, params, plant: HoopPlant | None = None):
    """Add the `HoopPlant` (named ``hoop``) and the selector ``rolling_state`` of its
    ``continuous_state`` and ``mode`` outputs: the controllers see [theta, theta_dot, psi,
    psi_dot], the ``state`` output's first four entries (in free fall psi_dot is the polar rate
    of px, py, vx, vy); the only Python call per evaluation is the plant's copy of its state.

    Parameters
    ----------
    builder : DiagramBuilder
    params : HoopParams
        The plant's parameters (when ``plant`` is not given).
    plant : HoopPlant, optional
        The plant to add (a subclass such as one with pushes); a new `HoopPlant` by default.
    """
    plant = builder.AddNamedSystem("hoop", plant if plant is not None else HoopPlant(params))
    stack = builder.AddNamedSystem("state_and_mode", Multiplexer([len(HoopState._fields), 1]))
    selector = builder.AddNamedSystem("rolling_state", _rolling_state_selector())
    builder.Connect(plant.GetOutputPort("continuous_state"), stack.get_input_port(0))
    builder.Connect(plant.GetOutputPort("mode"), stack.get_input_port(1))
    builder.Connect(stack.get_output_port(0), selector.get_input_port(0))
    return plant, selector


def _rolling_state_selector():
    """[theta, theta_dot, psi, psi_dot] of [continuous state, mode] as a `SymbolicVectorSystem`."""
    x = MakeVectorVariable(len(HoopState._fields) + 1, "x")
    s = HoopState(list(x[:-1]))
    in_flight = logical_and(x[-1] > float(Mode.OUTER), x[-1] < float(Mode.INNER))
    r2 = s.px * s.px + s.py * s.py
    polar_rate = (s.px * s.vy - s.py * s.vx) / if_then_else(in_flight, r2, Expression(1.0))
    output = [Expression(s.theta), Expression(s.theta_dot), Expression(s.psi),
              if_then_else(in_flight, polar_rate, Expression(s.psi_dot))]
    # A stateless SymbolicVectorSystem refuses Drake's time-derivative evaluation: one constant
    # state (zero derivative) keeps it continuous.
    constant = MakeVectorVariable(1, "unused")
    return SymbolicVectorSystem(state=constant, dynamics=[Expression(0.0)], input=x,
                                output=output, time_period=0.0)


def _initial_state(plan, x0):
    check_plan(plan)
    return plan.x_traj.value(0.0).ravel() if x0 is None else check_finite_vector("x0", x0, 4)


def build_loop_diagram(plan, *, feedback: bool = True, design: TvlqrDesign | None = None,
                       period: float | None = None, u_max: float | None = None,
                       builder_hook=None, plant_params: HoopParams | None = None):
    """The Task-1 closed loop: `HoopPlant` -> state selector -> `TrajectoryStabilizer` -> plant.

    Parameters
    ----------
    plan : PlannedTrajectory
    feedback : bool
        False for the feedforward (nominal input) run.
    design : TvlqrDesign, optional
        `design_loop_tvlqr` of ``plan`` by default.
    period : float, optional
        Sampling period of the controller, s (None: continuous).
    u_max : float, optional
        Saturation, the plan's by default.
    builder_hook : callable, optional
        ``builder_hook(builder, parts)`` is called before ``Build`` (e.g. to attach a Meshcat
        visualiser to ``parts["plant"]``'s ``state`` and ``mode`` ports); it may add entries to
        ``parts``.
    plant_params : HoopParams, optional
        The true plant (a model mismatch); the plan's parameters by default. The controller
        keeps the plan's model.

    Returns
    -------
    (Diagram, dict)
        The diagram and its named parts: ``plant`` (`HoopPlant`), ``rolling_state`` (the
        state selector), ``controller`` (`TrajectoryStabilizer`).
    """
    check_plan(plan)
    builder = DiagramBuilder()
    plant, selector = add_plant_and_selector(builder, plant_params or plan.params)
    controller = builder.AddNamedSystem("controller", make_loop_controller(
        plan, feedback, design=design, period=period, u_max=u_max))
    builder.Connect(selector.get_output_port(0), controller.GetInputPort("state"))
    builder.Connect(controller.GetOutputPort("hoop_acceleration"),
                    plant.GetInputPort("hoop_acceleration"))
    parts = {"plant": plant, "rolling_state": selector, "controller": controller}
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name("loop" + ("" if feedback else "_feedforward"))
    return diagram, parts


def _simulate(diagram, parts, x0, t_final, signals, settings):
    context = diagram.CreateDefaultContext()
    plant = parts["plant"]
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.OUTER)
    return simulate_hybrid(diagram, plant, t_final, context=context, signals=signals,
                           **settings)


def loop_summary(trajectory: HybridTrajectory, psi_target: float = LOOP_PSI_FINAL) -> dict:
    """Summary of a Task-1 run.

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record (the hoop plant's 8-vector and its mode jumps).
    psi_target : float, optional
        The loop's final angle psi, rad; ``LOOP_PSI_FINAL`` (-2 pi, one loop) by default.

    Returns
    -------
    dict
        ``completed_loop`` (never left the outer hoop, passed the top on the way to
        ``psi_target``, at psi = -pi or +pi by its sign, and ended within 0.1 rad of it), ``left_hoop`` (the release witness of gamma_1 fired),
        ``left_hoop_time`` (s or None), ``final_error`` (``psi``, ``psi_dot``, ``theta_dot`` at the
        end, rad and rad/s; psi relative to ``psi_target``), ``t_final``, ``termination`` (why
        the run stopped early, e.g. its wall-time budget; None for a run to its end).
    """
    psi_target = check_finite_number("psi_target", psi_target)
    leaves = [t for t, a, b in trajectory.events if a == Mode.OUTER and b == Mode.FREE]
    x_end = trajectory.state[-1]
    psi = trajectory.column("psi")
    final_error = {"psi": float(x_end[2] - psi_target), "psi_dot": float(x_end[3]),
                   "theta_dot": float(x_end[1])}
    completed = (not leaves and float(np.max(np.sign(psi_target) * psi)) >= math.pi
                 and abs(final_error["psi"]) < 0.1)
    return {"completed_loop": bool(completed), "left_hoop": bool(leaves),
            "left_hoop_time": float(leaves[0]) if leaves else None,
            "final_error": final_error, "t_final": float(trajectory.t[-1]),
            "termination": trajectory.termination}


def judge_loop(trajectory: HybridTrajectory, plan) -> tuple[bool, str, dict]:
    """Task 1's success criterion on a run: (success, failure reason, `loop_summary`).

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record.
    plan : PlannedTrajectory
        The loop plan that was tracked; its final psi (``plan.x_final[2]``) is the target.
    """
    summary = loop_summary(trajectory, plan.x_final[2])
    if summary["completed_loop"]:
        return True, "", summary
    if summary["left_hoop"]:
        return False, f"left the outer hoop at t = {summary['left_hoop_time']:.3f} s", summary
    return False, (f"did not complete the loop: final psi error "
                   f"{summary['final_error']['psi']:+.3f} rad"), summary


def run_loop(plan, *, feedback: bool = True, x0=None, t_final=None,
             design: TvlqrDesign | None = None, period: float | None = None,
             u_max: float | None = None, builder_hook=None,
             plant_params: HoopParams | None = None):
    """Simulate Task 1's closed loop on the hybrid plant.

    Parameters
    ----------
    plan : PlannedTrajectory
    feedback : bool
        True: TVLQR then hold LQR; False: the nominal input alone (FF).
    x0 : array_like (4,), optional
        Initial [theta, theta_dot, psi, psi_dot]; the plan's x*(0) (rest at the bottom) by default.
    t_final : float, optional
        End time, s, at most `MAX_LOOP_T_FINAL`; Tf + 2 s by default (time for the hold LQR
        to settle the ball).
    design, period, u_max, builder_hook, plant_params
        As in `build_loop_diagram`.

    Returns
    -------
    (HybridTrajectory, dict)
        The run (with signal ``u``) and its `loop_summary`.
    """
    x0 = _initial_state(plan, x0)
    t_final = plan.Tf + 2.0 if t_final is None else check_duration(
        "t_final", t_final, maximum=MAX_LOOP_T_FINAL, allow_zero=True)
    diagram, parts = build_loop_diagram(plan, feedback=feedback, design=design, period=period,
                                        u_max=u_max, builder_hook=builder_hook,
                                        plant_params=plant_params)
    signals = {"u": parts["controller"].GetOutputPort("hoop_acceleration")}
    trajectory = _simulate(diagram, parts, x0, t_final, signals, LOOP_SIMULATION)
    return trajectory, loop_summary(trajectory, plan.x_final[2])


# -- Task 2 ---------------------------------------------------------------------------------------

def add_throw_controllers(builder, plan, *, design: TvlqrDesign | None = None,
                          period: float | None = None, u_max: float | None = None,
                          feedback: bool = True) -> dict:
    """Add Task 2's controllers to ``builder``: throw TVLQR, balancing LQR and the supervisor.

    The throw controller is a `TrajectoryStabilizer` along the throw plan that coasts (u = 0)
    after Tf; the balancing controller is `make_balance_controller`; the `ModeSupervisor` picks
    one of them, or coasting, from the plant's mode. Nothing is connected to the controllers'
    ``state`` inputs or to the supervisor's ``mode`` input: the caller feeds them (the true state
    and mode here, the estimates in the rig loop).

    Parameters
    ----------
    builder : DiagramBuilder
    plan : PlannedThrow
    design : TvlqrDesign, optional
        The throw TVLQR; `design_throw_tvlqr` ``(plan, period)`` by default (continuous, or
        discretised for the zero-order hold of a sampled controller). A continuous design may
        also be sampled.
    period : float, optional
        Sampling period of both controllers (None: continuous).
    u_max : float, optional
        Saturation, the plan's u_max by default.
    feedback : bool
        False: the throw's nominal input alone (the balancing LQR still takes over on landing).

    Returns
    -------
    dict
        Systems ``throw_controller``, ``balance_controller``, ``supervisor`` (also as
        ``controller``); ``command`` (the supervisor's ``hoop_acceleration`` port),
        ``state_inputs`` (the two ``state`` input ports) and ``mode_inputs`` (the supervisor's).
    """
    u_max = plan.u_max if u_max is None else u_max
    design = design if design is not None else design_throw_tvlqr(plan, period)
    throw = builder.AddNamedSystem("throw_controller", TrajectoryStabilizer(
        design, feedback=feedback, u_max=u_max, period=period))
    balance = builder.AddNamedSystem("balance_controller", make_balance_controller(
        plan.params, u_max=u_max, period=period))
    supervisor = builder.AddNamedSystem("supervisor", ModeSupervisor())
    builder.Connect(throw.GetOutputPort("hoop_acceleration"), supervisor.GetInputPort("throw"))
    builder.Connect(balance.GetOutputPort("hoop_acceleration"), supervisor.GetInputPort("balance"))
    return {"throw_controller": throw, "balance_controller": balance, "supervisor": supervisor,
            "controller": supervisor, "command": supervisor.GetOutputPort("hoop_acceleration"),
            "state_inputs": [throw.GetInputPort("state"), balance.GetInputPort("state")],
            "mode_inputs": [supervisor.GetInputPort("mode")]}


def build_throw_diagram(plan, *, feedback: bool = True, design: TvlqrDesign | None = None,
                        period: float | None = None, u_max: float | None = None,
                        builder_hook=None, plant_params: HoopParams | None = None):
    """The Task-2 closed loop: `HoopPlant` with the throw / balance controllers and the supervisor.

    The plant's rolling state (from the ``rolling_state`` selector) feeds both controllers, its
    ``mode`` output the `ModeSupervisor`, whose ``hoop_acceleration`` drives the plant.

    Parameters
    ----------
    plan : PlannedThrow
    feedback, design, period, u_max
        As in `add_throw_controllers`.
    builder_hook : callable, optional
        ``builder_hook(builder, parts)`` called before ``Build`` (e.g. `drake_hoop.viz.attach_meshcat`).
    plant_params : HoopParams, optional
        As in `build_loop_diagram`.

    Returns
    -------
    (Diagram, dict)
        The diagram and its named systems: ``plant``, ``rolling_state``, ``throw_controller``,
        ``balance_controller``, ``supervisor`` (also ``controller``).
    """
    check_plan(plan)
    builder = DiagramBuilder()
    plant, selector = add_plant_and_selector(builder, plant_params or plan.params)
    added = add_throw_controllers(builder, plan, design=design, period=period, u_max=u_max,
                                  feedback=feedback)
    for port in added.pop("state_inputs"):
        builder.Connect(selector.get_output_port(0), port)
    for port in added.pop("mode_inputs"):
        builder.Connect(plant.GetOutputPort("mode"), port)
    builder.Connect(added.pop("command"), plant.GetInputPort("hoop_acceleration"))
    parts = {"plant": plant, "rolling_state": selector, **added}
    if builder_hook is not None:
        builder_hook(builder, parts)
    diagram = builder.Build()
    diagram.set_name("throw")
    return diagram, parts


def throw_summary(trajectory: HybridTrajectory, plan=None, window: float = 2.0) -> dict:
    """Summary of a Task-2 run.

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record.
    plan : PlannedThrow, optional
        The throw plan; with it (and its predicted ``landing``) the landing time error is reported.
        None by default.
    window : float, optional
        Length of the final interval over which the psi error on the inner hoop is taken, s (2.0
        by default).

    Returns
    -------
    dict
        ``released`` / ``release_time`` (first OUTER -> FREE), ``landed`` (a FREE -> INNER jump),
        ``landing_time``, ``landing_psi``, ``landing_psi_dot`` (just after the reset),
        ``stayed_on_inner`` (no INNER -> FREE after landing and still on the inner hoop at the
        end), ``time_on_inner`` (s), ``worst_psi_error_last_2s`` (max |psi - pi| over the last
        ``window`` seconds, psi wrapped, only if the ball was on the inner hoop all that time,
        else None), and, with ``plan``, the ``landing_time_error`` against the prediction.
    """
    window = check_positive("window", window)
    events = trajectory.events
    releases = [t for t, a, b in events if a == Mode.OUTER and b == Mode.FREE]
    landings = [t for t, a, b in events if a == Mode.FREE and b == Mode.INNER]
    out = {"released": bool(releases), "release_time": releases[0] if releases else None,
           "landed": bool(landings), "landing_time": None, "landing_psi": None,
           "landing_psi_dot": None, "stayed_on_inner": False, "time_on_inner": 0.0,
           "worst_psi_error_last_2s": None, "t_final": float(trajectory.t[-1])}
    if landings:
        t_land = landings[0]
        k = int(np.flatnonzero((trajectory.t == t_land) & (trajectory.mode == Mode.INNER))[0])
        out.update(landing_time=float(t_land), landing_psi=float(trajectory.state[k, 2]),
                   landing_psi_dot=float(trajectory.state[k, 3]))
        falls = [t for t, a, b in events if a == Mode.INNER and b == Mode.FREE and t >= t_land]
        out["stayed_on_inner"] = not falls and int(trajectory.mode[-1]) == Mode.INNER
        out["time_on_inner"] = float((falls[0] if falls else trajectory.t[-1]) - t_land)
        last = trajectory.t >= trajectory.t[-1] - window
        if out["stayed_on_inner"] and t_land <= trajectory.t[-1] - window:
            error = wrap_angle(trajectory.column("psi")[last] - math.pi)
            out["worst_psi_error_last_2s"] = float(np.max(np.abs(error)))
        if plan is not None and getattr(plan, "landing", None) is not None:
            out["landing_time_error"] = float(t_land - plan.landing.time)
    out["termination"] = trajectory.termination  # a budget reached, or None
    return out


def balance_outcome(trajectory, settle_psi: float = 0.3):
    """Whether a run ends balanced on the inner hoop: (balanced, reason).

    Balanced: the ball landed on the inner hoop, never left it afterwards, and ends within
    ``settle_psi`` rad of the top (psi = pi modulo 2 pi).

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record (it may start on the inner hoop, as a balancing probe does).
    settle_psi : float, optional
        The largest allowed final distance from the top of the inner hoop, rad (0.3 by default).
    """
    landings = [t for t, a, b in trajectory.events if a == Mode.FREE and b == Mode.INNER]
    if trajectory.mode[0] == Mode.INNER:
        landings.insert(0, float(trajectory.t[0]))  # started there (a balancing probe)
    if not landings:
        return False, f"never landed on the inner hoop (modes seen: " \
                      f"{sorted(Mode(m).name for m in set(trajectory.mode))})"
    falls = [t for t, a, b in trajectory.events if a == Mode.INNER and b == Mode.FREE]
    if falls and falls[-1] >= landings[-1] or trajectory.mode[-1] != Mode.INNER:
        t_fall = falls[-1] if falls else trajectory.t[-1]
        return False, f"landed on the inner hoop at t = {landings[0]:.3f} s, fell off at " \
                      f"t = {t_fall:.3f} s"
    error = wrap_angle(trajectory.column("psi")[-1] - math.pi)
    if abs(error) > settle_psi:
        return False, f"on the inner hoop but {error:+.2f} rad from the top at the end"
    return True, ""


def judge_throw(trajectory: HybridTrajectory, plan) -> tuple[bool, str, dict]:
    """Task 2's success criterion on a run: (success, failure reason, `throw_summary` with
    ``balanced``, ``final_psi`` and ``final_mode``); success is `balance_outcome`.

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record.
    plan : PlannedThrow or None
        The throw plan, passed to `throw_summary` for the landing time error.
    """
    ok, reason = balance_outcome(trajectory)
    summary = throw_summary(trajectory, plan)
    summary.update(balanced=ok, final_psi=float(trajectory.column("psi")[-1]),
                   final_mode=Mode(int(trajectory.mode[-1])).name)
    return ok, reason, summary


def run_throw(plan, *, feedback: bool = True, x0=None, t_final: float = 6.0,
              design: TvlqrDesign | None = None, period: float | None = None,
              u_max: float | None = None, builder_hook=None,
              plant_params: HoopParams | None = None):
    """Simulate Task 2's closed loop on the hybrid plant: the throw, the flight, the landing on
    the inner hoop and the balancing there.

    Parameters
    ----------
    plan : PlannedThrow
        The throw (`plan_throw`); its Tf sets the release window of `throw_simulation`.
    feedback : bool
        False: the nominal throw input alone until the ball leaves (FF), then coasting; the
        balancing LQR still takes over on landing.
    x0 : array_like (4,), optional
        Initial rolling state; rest at the bottom (the plan's x*(0)) by default.
    t_final : float
        End time, s (at most `MAX_LOOP_T_FINAL`).
    design, period, u_max, builder_hook, plant_params
        As in `build_throw_diagram`.

    Returns
    -------
    (HybridTrajectory, dict)
        The run (signals ``u`` and ``active``: 1 throw, 2 coast, 3 balance) and its
        `throw_summary`.
    """
    x0 = _initial_state(plan, x0)
    t_final = check_duration("t_final", t_final, maximum=MAX_LOOP_T_FINAL, allow_zero=True)
    diagram, parts = build_throw_diagram(plan, feedback=feedback, design=design, period=period,
                                         u_max=u_max, builder_hook=builder_hook,
                                         plant_params=plant_params)
    supervisor = parts["supervisor"]
    signals = {"u": supervisor.GetOutputPort("hoop_acceleration"),
               "active": supervisor.GetOutputPort("active")}
    trajectory = _simulate(diagram, parts, x0, t_final, signals, throw_simulation(plan))
    return trajectory, throw_summary(trajectory, plan)


def run_balance(params: HoopParams | None = None, *, psi_offset: float = 0.1,
                t_final: float = 3.0, psi_dot0: float = 0.0, x0=None, Q=None, R=None,
                u_max: float = 100.0, period: float | None = None):
    """The balancing LQR alone: the ball starts on the inner hoop ``psi_offset`` from its top.

    Parameters
    ----------
    params : HoopParams, optional
    psi_offset : float
        Initial psi - pi, rad.
    t_final : float
        Duration, s (at most `MAX_LOOP_T_FINAL`).
    psi_dot0 : float
        Initial ball rate, rad/s.
    x0 : array_like (4,), optional
        The full initial state [theta, theta_dot, psi, psi_dot] on the inner hoop; when given,
        ``psi_offset`` and ``psi_dot0`` are not used.
    Q, R, u_max, period
        As in `make_balance_controller`.

    Returns
    -------
    (HybridTrajectory, dict)
        The run and ``{"stayed_on_inner", "final_psi_error", "worst_psi_error_last_1s"}``.
    """
    params = check_instance_or_default("params", params, HoopParams)
    if x0 is None:
        psi_offset = check_finite_number("psi_offset", psi_offset)
        psi_dot0 = check_finite_number("psi_dot0", psi_dot0)
        x0 = [0.0, 0.0, math.pi + psi_offset, psi_dot0]
    else:
        x0 = check_finite_vector("x0", x0, 4)
    t_final = check_duration("t_final", t_final, maximum=MAX_LOOP_T_FINAL, allow_zero=True)
    builder = DiagramBuilder()
    plant, selector = add_plant_and_selector(builder, params)
    lqr = builder.AddNamedSystem("balance_controller", make_balance_controller(
        params, Q, R, u_max=u_max, period=period))
    builder.Connect(selector.get_output_port(0), lqr.GetInputPort("state"))
    builder.Connect(lqr.GetOutputPort("hoop_acceleration"), plant.GetInputPort("hoop_acceleration"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, Mode.INNER)
    trajectory = simulate_hybrid(diagram, plant, t_final, context=context,
                                 signals={"u": lqr.GetOutputPort("hoop_acceleration")},
                                 **IDEAL_SIMULATION)
    error = wrap_angle(trajectory.column("psi") - math.pi)
    last = trajectory.t >= trajectory.t[-1] - 1.0
    return trajectory, {"stayed_on_inner": bool(np.all(trajectory.mode == Mode.INNER)),
                        "final_psi_error": float(error[-1]),
                        "worst_psi_error_last_1s": float(np.max(np.abs(error[last])))}
