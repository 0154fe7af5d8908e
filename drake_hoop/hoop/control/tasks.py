"""The two tasks of the double hoop as objects: what the ideal loop, the rig loop, the Monte Carlo
and the command line take.

A task carries how to make its plan, its controller design, how to add its controllers to a
diagram and its success judge:

- `LOOP` (`LoopTask`, Task 1): roll the ball once around the outer hoop and hold it at the bottom
  (docs/modelling.md, "Task 1").
- `THROW` (`ThrowTask`, Task 2): throw the ball onto the top of the inner hoop and balance it
  there (docs/modelling.md, "Task 2").
- `SWING` (`SwingTask`): swing the ball up to psi = amplitude and back to rest at the bottom,
  with the loop's controllers (a `LoopTask` with its own plan and judge).

`LOOP` also runs the plans of `plan_loop` with other ``loops`` and ``direction``: its judge and
its `LoopTask.psi_target` take the target from the plan's end, psi*(Tf).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

from .controllers import make_loop_controller
from .lqr import TvlqrDesign, design_loop_tvlqr
from .sampled_lqr import design_throw_tvlqr
from .loops import add_throw_controllers, judge_loop, judge_throw, run_loop, run_throw
from ..planning.plans import plan_loop, plan_swing, plan_throw
from .swing import judge_swing, plan_peak, swing_summary

__all__ = ["LoopTask", "ThrowTask", "SwingTask", "LOOP", "THROW", "SWING", "LOOP_REST_RATE",
           "loop_at_rest"]

#: Task 1 ends at rest: besides psi within 0.1 rad of its target (`judge_loop`), the ball's rate
#: at the end of the run must be at most this, rad/s. A ball still swinging through the bottom
#: within 0.1 rad of it (small oscillations at sqrt(c_o / a_o), about 7.9 rad/s with Table 1)
#: moves at up to 0.8 rad/s; this bound asks for a ball that has settled.
LOOP_REST_RATE = 0.3


def loop_at_rest(trajectory, rest_rate: float = LOOP_REST_RATE) -> tuple[bool, str]:
    """Whether a Task-1 run ends with the ball at rest: |psi_dot| at its last sample <= rest_rate.

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record (its ``psi_dot`` column).
    rest_rate : float, optional
        The largest |psi_dot| at the end that counts as at rest, rad/s (``LOOP_REST_RATE``, 0.3, by
        default).

    Returns
    -------
    (bool, str)
        The verdict and, if it fails, the reason (the final psi_dot and the bound).
    """
    rate = float(trajectory.column("psi_dot")[-1])
    if abs(rate) <= rest_rate:
        return True, ""
    return False, (f"did not come to rest: final psi_dot {rate:+.3f} rad/s "
                   f"(|psi_dot| <= {rest_rate:g} required)")


@dataclasses.dataclass(frozen=True)
class LoopTask:
    """Task 1: the loop-the-loop (TVLQR along the plan, then the stationary hold).

    ``name`` (``"loop"``) names the task's rig diagram (``loop_hardware``) and its Monte Carlo
    results. The class attributes tell the rig loop (`drake_hoop.hoop.rig`) what the task needs
    there beyond its controllers: ``rig_blocks``, the names of rig blocks put after the
    controllers (none); ``keeps_takeoffs``, the EKF's default for a take-off it sees (off: the
    ball stays on the outer hoop); ``leads_feedforward``, whether the rig may lead the nominal
    input to cancel the drive's lag (no).
    """

    name: str = "loop"
    rig_blocks: ClassVar[tuple] = ()
    keeps_takeoffs: ClassVar[bool] = False
    leads_feedforward: ClassVar[bool] = False

    def plan(self, **options):
        """`plan_loop` with ``options``."""
        return plan_loop(**options)

    def design(self, plan, period: float | None = None) -> TvlqrDesign:
        """The controller design: `design_loop_tvlqr` (a continuous design, also sampled)."""
        return design_loop_tvlqr(plan)

    def add_controllers(self, builder, plan, *, period: float | None = None,
                        u_max: float | None = None, design: TvlqrDesign | None = None) -> dict:
        """Add the task's controller to ``builder``.

        Returns
        -------
        dict
            ``controller`` (the system), ``command`` (the port of u), ``state_inputs`` and
            ``mode_inputs`` (the input ports the caller feeds: state and mode).
        """
        controller = builder.AddNamedSystem("controller", make_loop_controller(
            plan, design=design, period=period, u_max=u_max))
        return {"controller": controller, "command": controller.GetOutputPort("hoop_acceleration"),
                "state_inputs": [controller.GetInputPort("state")], "mode_inputs": []}

    def run(self, plan, **options):
        """The ideal closed loop: `run_loop` ``(plan, **options)``."""
        return run_loop(plan, **options)

    def judge(self, trajectory, plan) -> tuple[bool, str, dict]:
        """Success, failure reason and summary of a run: `judge_loop`, and the ball at rest at
        the end (`loop_at_rest`)."""
        ok, reason, summary = judge_loop(trajectory, plan)
        if ok:
            ok, reason = loop_at_rest(trajectory)
        return ok, reason, summary

    def psi_target(self, plan) -> float:
        """The ball angle the run is judged against: psi*(Tf) (direction 2 pi loops), rad."""
        return float(plan.x_final[2])

    def title(self, plan) -> str:
        """The figure's title: which loop, and the plan's final time."""
        loops = round(abs(self.psi_target(plan)) / (2.0 * math.pi))
        direction = 1 if self.psi_target(plan) > 0 else -1
        what = ("Task 1, loop-the-loop" if (loops, direction) == (1, -1) else
                f"{loops} loop{'s' if loops > 1 else ''}, direction {direction:+d}")
        return f"{what}: plan (Tf = {plan.Tf:.2f} s), FB and FF"


@dataclasses.dataclass(frozen=True)
class ThrowTask:
    """Task 2: the throw (throw TVLQR, coasting in flight, balancing LQR under the supervisor).

    ``name`` is ``"throw"``. On the rig the ball's flight is for good (``keeps_takeoffs``), the
    `LandingSpeedMatcher` and the `DriveBalancer` follow the controllers (``rig_blocks``) and the
    throw TVLQR's nominal input may lead (``leads_feedforward``; `RigConfig.throw_lead`).
    """

    name: str = "throw"
    rig_blocks: ClassVar[tuple] = ("landing_matcher", "drive_balancer")
    keeps_takeoffs: ClassVar[bool] = True
    leads_feedforward: ClassVar[bool] = True

    def plan(self, **options):
        """`plan_throw` with ``options``."""
        return plan_throw(**options)

    def design(self, plan, period: float | None = None) -> TvlqrDesign:
        """The throw TVLQR for a continuous (``period=None``) or a sampled controller:
        `design_throw_tvlqr`."""
        return design_throw_tvlqr(plan, period)

    def add_controllers(self, builder, plan, *, period: float | None = None,
                        u_max: float | None = None, design: TvlqrDesign | None = None) -> dict:
        """Add the throw, balance and supervisor systems (`add_throw_controllers`)."""
        return add_throw_controllers(builder, plan, design=design, period=period, u_max=u_max)

    def run(self, plan, **options):
        """The ideal closed loop: `run_throw` ``(plan, **options)``."""
        return run_throw(plan, **options)

    def judge(self, trajectory, plan) -> tuple[bool, str, dict]:
        """Success, failure reason and summary of a run: `judge_throw`."""
        return judge_throw(trajectory, plan)


#: Task 1, the loop.
LOOP = LoopTask()
#: Task 2, the throw.
THROW = ThrowTask()


@dataclasses.dataclass(frozen=True)
class SwingTask(LoopTask):
    """The swing: up to psi = amplitude, momentarily at rest there, and back to rest at the bottom.

    The loop's controllers stabilise it (TVLQR along the plan, then the hold LQR at psi = 0), so
    only the plan, the judge and the run's summary differ from `LoopTask`. ``name`` is
    ``"swing"``.
    """

    name: str = "swing"

    def plan(self, amplitude: float, **options):
        """`plan_swing` ``(amplitude, **options)``, the amplitude in rad."""
        return plan_swing(amplitude, **options)

    def run(self, plan, **options):
        """The ideal closed loop (`run_loop` ``(plan, **options)``) and its `swing_summary`."""
        trajectory, _ = run_loop(plan, **options)
        return trajectory, swing_summary(trajectory, plan_peak(plan))

    def judge(self, trajectory, plan) -> tuple[bool, str, dict]:
        """Success, failure reason and summary of a run: `judge_swing`."""
        return judge_swing(trajectory, plan)

    def psi_target(self, plan) -> float:
        """The swing's peak angle, the plan's (`plan_peak`), rad."""
        return plan_peak(plan)

    def title(self, plan) -> str:
        """The figure's title: the amplitude and the plan's final time."""
        return (f"Swing to psi = {math.degrees(self.psi_target(plan)):.1f} deg and back: plan "
                f"(Tf = {plan.Tf:.2f} s), FB and FF")


#: The swing up to an amplitude and back.
SWING = SwingTask()
