"""Simulating the hybrid hoop plant on its own: `simulate_hoop` and the input sources it accepts."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import Trajectory

from ...hybrid import HybridTrajectory, simulate_hybrid
from ...checks import (check_duration, check_finite_vector, check_instance_or_default,
                       check_positive)
from .params import HoopParams
from .plant import HoopPlant, Mode, parse_mode
__all__ = ["simulate_hoop", "FunctionSource", "input_source", "MAX_HOOP_ACCELERATION"]
__all__ = ["simulate_hoop", "FunctionSource", "input_source"]


class FunctionSource(LeafSystem):
    """A source whose output is ``f(t)``.

    Ports
    -----
    output ``y`` (size): ``f(t)`` (values must be finite).

    Parameters
    ----------
    f : callable
        ``f(t)`` -> float or array_like of ``size`` finite numbers, the output at time ``t`` (s).
    size : int, optional
        The size of the output ``y``; 1 by default.
    """

    def __init__(self, f, size: int = 1):
        super().__init__()
        self._f = f
        self.DeclareVectorOutputPort("y", BasicVector(size), self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def _calc(self, context, output):
        t = context.get_time()
        value = np.asarray(self._f(t), dtype=float).reshape(-1)
        if value.size != output.size() or not np.all(np.isfinite(value)):
            raise ValueError(f"input function returned {value.tolist()} at t={t}; "
                             f"expected {output.size()} finite number(s)")
        output.SetFromVector(value)


#: Largest constant hoop acceleration of `simulate_hoop`, rad/s^2 (beyond it the flow is too stiff
#: to simulate in reasonable time, and far beyond the rig).
MAX_HOOP_ACCELERATION = 1000.0


def input_source(u, size: int = 1):
    """A Drake source system for ``u``: a number (or vector), a callable ``u(t)`` or a Trajectory.

    Parameters
    ----------
    u : float, array_like, callable or Trajectory
        The input: a number (repeated ``size`` times) or a vector of ``size`` numbers (a
        `ConstantVectorSource`), a callable ``u(t)`` (a `FunctionSource`) or a Drake Trajectory with
        ``size`` rows (a `TrajectorySource`).
    size : int, optional
        The size of the input; 1 by default.
    """
    if isinstance(u, Trajectory):
        if u.rows() != size:
            raise ValueError(f"u trajectory must have {size} row(s), got {u.rows()}")
        return TrajectorySource(u)
    if callable(u):
        return FunctionSource(u, size)
    value = check_finite_vector("u", u)
    value = np.repeat(value, size) if value.size == 1 else check_finite_vector("u", u, size)
    return ConstantVectorSource(value)


def simulate_hoop(x0, mode=Mode.OUTER, u=0.0, t_final=1.0, params=None, accuracy=1e-9,
                  touchdown=None, **run_options) -> HybridTrajectory:
    """Simulate the hybrid hoop plant from ``x0`` under the open-loop input ``u``.

    Parameters
    ----------
    x0 : array_like
        [theta, theta_dot, psi, psi_dot] for a rolling mode; for ``Mode.FREE`` the 8-vector
        [theta, theta_dot, psi, psi_dot, r, r_dot, phi, phi_dot].
    mode : Mode, int or str
        The initial mode.
    u : float, callable or Trajectory
        Hoop acceleration theta_ddot, rad/s^2: a constant (of magnitude at most
        `MAX_HOOP_ACCELERATION`), ``u(t)``, or a Drake trajectory.
    t_final : float
        Duration, s (in [0, `drake_hoop.checks.MAX_SIMULATED_TIME`]).
    params : HoopParams, optional
    accuracy : float
        Integrator accuracy (of the fifth-order Runge-Kutta with a free step, the default here;
        at this accuracy the energy of a frictionless roll is kept to better than 1e-8
        relative).
    touchdown : {None, "paper", "no_slip"}
        The touchdown reset map (see `HoopPlant`; None: the spin model's own).
    **run_options
        Passed to `drake_hoop.hybrid.simulate_hybrid`: ``sample_period`` (1 ms by default),
        ``record`` (``"events"`` keeps only the jumps and the ends), ``integrator``
        (``"runge_kutta5"`` here), ``max_step`` (None here), ``event_tolerance``
        (``min(accuracy, 1e-9)`` s here), ``max_steps``, ``max_wall_time`` (a budget that ends
        the run with a ``termination``).

    Returns
    -------
    HybridTrajectory
        Samples every ``sample_period``, with the instants just before and after each jump;
        ``state`` holds the plant's 8-vector output.
    """
    mode = parse_mode(mode)
    size = 8 if mode is Mode.FREE else 4
    x0 = check_finite_vector("x0", x0, size)  # the plant also checks r in free fall
    t_final = check_duration("t_final", t_final, allow_zero=True)
    accuracy = check_positive("accuracy", accuracy)
    params = check_instance_or_default("params", params, HoopParams)
    if not (callable(u) or isinstance(u, Trajectory)):
        peak = float(np.max(np.abs(check_finite_vector("u", u))))
        if peak > MAX_HOOP_ACCELERATION:
            raise ValueError(f"u must be of magnitude <= {MAX_HOOP_ACCELERATION:g} rad/s^2 (the "
                             f"rig's motor gives 300), got {u!r}")
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("hoop", HoopPlant(params, touchdown))
    source = builder.AddNamedSystem("input", input_source(u))
    builder.Connect(source.get_output_port(0), plant.get_input_port(0))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.set_initial_state(plant.GetMyMutableContextFromRoot(context), x0, mode)
    # The open-loop flows are smooth between jumps: a fifth-order step, free of any cap; jumps
    # isolated to 1 ns (tighter at a tighter accuracy), which keeps states after a chain of
    # them within 1e-5 of a run at accuracy 1e-10.
    run_options = {"integrator": "runge_kutta5", "max_step": None,
                   "event_tolerance": min(accuracy, 1e-9), **run_options}
    return simulate_hybrid(diagram, plant, t_final, context=context, accuracy=accuracy,
                           **run_options)
