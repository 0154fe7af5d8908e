"""The swing on the outer hoop: how far a run went, and its success judge.

A swing plan (`drake_hoop.hoop.planning.plan_swing`) takes the ball from rest at the bottom up to
psi = amplitude, momentarily at rest there, and back to rest at the bottom; it is stabilised like
the loop (TVLQR along the plan, then the hold LQR at psi = 0), so the ideal and the rig loop run
it with the loop's controllers. `swing_summary` measures a run, `judge_swing` decides it.
"""

from __future__ import annotations

import numpy as np

from ...checks import check_finite_number, check_positive
from ...hybrid import HybridTrajectory
from .loops import loop_summary

__all__ = ["SWING_AMPLITUDE_TOLERANCE", "SWING_REST_TOLERANCE", "plan_peak", "swing_summary",
           "judge_swing"]

#: Allowed |peak psi - amplitude| of a successful swing, rad.
SWING_AMPLITUDE_TOLERANCE = 0.1
#: Allowed |psi| at the end of a successful swing (back at the bottom), rad.
SWING_REST_TOLERANCE = 0.1


def _signed_peak(t, psi, amplitude):
    """The extreme psi on the amplitude's side and its time."""
    side = 1.0 if amplitude >= 0 else -1.0
    k = int(np.argmax(side * psi))
    return float(psi[k]), float(t[k])


def plan_peak(plan) -> float:
    """The swing plan's peak angle (its extreme psi, signed), rad: the amplitude it reaches."""
    t, x, _ = plan.sample(1e-3)
    k = int(np.argmax(np.abs(x[:, 2])))
    return float(x[k, 2])


def swing_summary(trajectory: HybridTrajectory, amplitude: float,
                  amplitude_tolerance: float = SWING_AMPLITUDE_TOLERANCE,
                  rest_tolerance: float = SWING_REST_TOLERANCE) -> dict:
    """Summary of a swing run.

    Parameters
    ----------
    trajectory : HybridTrajectory
    amplitude : float
        The target peak angle, rad.
    amplitude_tolerance, rest_tolerance : float
        Bounds of ``completed_swing`` on the peak error and on the final psi, rad.

    Returns
    -------
    dict
        ``completed_swing`` (never left the outer hoop, peak within ``amplitude_tolerance`` of
        ``amplitude`` and final psi within ``rest_tolerance`` of 0), ``amplitude``, ``peak_psi``
        and ``peak_time`` (the extreme psi on the amplitude's side), ``amplitude_error``
        (peak - amplitude), and ``left_hoop``, ``left_hoop_time``, ``final_error`` (psi relative
        to 0), ``t_final`` as in `drake_hoop.hoop.loops.loop_summary`.
    """
    amplitude = check_finite_number("amplitude", amplitude)
    amplitude_tolerance = check_positive("amplitude_tolerance", amplitude_tolerance)
    rest_tolerance = check_positive("rest_tolerance", rest_tolerance)
    base = loop_summary(trajectory, psi_target=0.0)
    del base["completed_loop"]
    peak, peak_time = _signed_peak(trajectory.t, trajectory.column("psi"), amplitude)
    error = peak - amplitude
    completed = (not base["left_hoop"] and abs(error) <= amplitude_tolerance
                 and abs(base["final_error"]["psi"]) <= rest_tolerance)
    return {"completed_swing": bool(completed), "amplitude": amplitude, "peak_psi": peak,
            "peak_time": peak_time, "amplitude_error": float(error), **base}


def judge_swing(trajectory: HybridTrajectory, plan) -> tuple[bool, str, dict]:
    """The swing's success criterion on a run: (success, failure reason, `swing_summary`), the
    amplitude being the plan's peak (`plan_peak`).

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record.
    plan : PlannedTrajectory
        The swing plan that was tracked (from `plan_swing`); its peak psi is the amplitude.
    """
    summary = swing_summary(trajectory, plan_peak(plan))
    if summary["completed_swing"]:
        return True, "", summary
    if summary["left_hoop"]:
        return False, f"left the outer hoop at t = {summary['left_hoop_time']:.3f} s", summary
    if abs(summary["amplitude_error"]) > SWING_AMPLITUDE_TOLERANCE:
        return False, (f"peak psi {summary['peak_psi']:+.3f} rad missed the amplitude "
                       f"{summary['amplitude']:+.3f} rad"), summary
    return False, (f"did not come back to rest: final psi {summary['final_error']['psi']:+.3f} "
                   f"rad"), summary
