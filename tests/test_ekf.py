"""The delay-compensated EKF as a numpy filter, driven step by step without a diagram, against the
Drake system that runs it."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from drake_hoop.hoop.model.params import Hoop, HoopParams, rolling_coefficients
from drake_hoop.hoop.model.plant import Mode
from drake_hoop.hoop.model.simulate import FunctionSource
from drake_hoop.hoop.rig.camera import tick_index
from drake_hoop.hoop.rig.ekf import DelayCompensatedFilter
from drake_hoop.hoop.rig.estimation import DelayCompensatedEKF

T = 0.02
TICKS = 60


def _inputs(seed=4):
    """Frames and commands of TICKS steps: a swing on the outer hoop seen with noise, the first
    two frames missing, a dropped frame, an outlier, and frames off the hoop (a flight)."""
    rng = np.random.default_rng(seed)
    k = np.arange(TICKS)
    rho = rolling_coefficients(HoopParams(), Hoop.OUTER).rho
    psi = 0.8 * np.cos(4.0 * k * T) + 2e-3 * rng.standard_normal(TICKS)
    psi[25] += 0.5  # an outlier, far outside the gate
    r = np.full(TICKS, rho)
    r[40:45] = rho - np.linspace(0.004, 0.02, 5)  # off the hoop, inwards
    valid = np.ones(TICKS)
    valid[[0, 1, 33]] = 0.0
    u = 20.0 * np.sin(2 * np.pi * k * T)
    return psi, r, valid, u


def _system_memories(settings, inputs):
    """The packed memory of the Drake system at mid-period after each tick, fed ``inputs``."""
    psi, r, valid, u = inputs
    builder = DiagramBuilder()
    ekf = builder.AddSystem(DelayCompensatedEKF(**settings))
    for name, values in (("psi_measured", psi), ("r_measured", r), ("frame_valid", valid)):
        source = builder.AddSystem(FunctionSource(lambda t, v=values: [v[tick_index(t, T)]]))
        builder.Connect(source.get_output_port(), ekf.GetInputPort(name))
    command = builder.AddSystem(FunctionSource(lambda t: [u[tick_index(t, T)]]))
    hold = builder.AddSystem(ZeroOrderHold(T, 1))  # u[k] held from tick k on, as a controller does
    builder.Connect(command.get_output_port(), hold.get_input_port())
    builder.Connect(hold.get_output_port(), ekf.GetInputPort("hoop_acceleration"))
    simulator = Simulator(builder.Build())
    context = ekf.GetMyContextFromRoot(simulator.get_context())
    packed = []
    for k in range(TICKS):
        simulator.AdvanceTo((k + 0.5) * T)
        packed.append(ekf.current_packed(context).copy())
    return np.array(packed)


@pytest.mark.parametrize("settings", [
    {},
    {"compensate_delay": False},
    {"latency_periods": 3, "motor_time_constant": 0.01},
    {"flight_model": "hold", "keep_takeoffs": True},
])
def test_numpy_filter_steps_are_the_systems_estimates_float_for_float(settings):
    inputs = _inputs()
    psi, r, valid, u = inputs
    settings = {"period": T, **settings}
    ekf_filter = DelayCompensatedFilter(**settings)
    memory = ekf_filter.initial_memory()
    stepped = []
    for k in range(TICKS):
        u_prev = u[k - 1] if k > 0 else 0.0  # no command was applied before the first step
        memory = ekf_filter.step(memory, k, psi[k], r[k], bool(valid[k]), u_prev)
        stepped.append(memory.pack())
    stepped = np.array(stepped)
    np.testing.assert_array_equal(_system_memories(settings, inputs), stepped)
    # The inputs reach the filter's branches: the gate, a dropped frame, a take-off and a landing.
    assert memory.rejected >= 1 and memory.missing == 1
    modes = stepped[:, 1]  # the filtered mode of each step
    assert set(modes) == {Mode.OUTER, Mode.FREE} and modes[-1] == Mode.OUTER
