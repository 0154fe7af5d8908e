"""How a rig run went: `rig_summary` (the ``hardware`` block of a task's JSON), the EKF's
estimation errors against the camera noise, the tracking error and the lost-ball stop's record."""

from __future__ import annotations

import numpy as np

from ...hybrid import HybridTrajectory
from ..model.plant import Mode
from .camera import psi_noise_std, tick_index
from .config import RigConfig

__all__ = ["rig_summary", "estimation_errors", "tracking_error", "lost_ball_summary",
           "SETTLE_TIME"]

#: The EKF's psi error is judged after this start-up time, s.
SETTLE_TIME = 0.2


def _per_tick(trajectory, name, period):
    """The signal's value at each tick k (its output is piecewise constant from tick to tick)."""
    ticks = np.array([tick_index(t, period) for t in trajectory.t])
    keep = np.flatnonzero(np.diff(np.append(-1, ticks)) > 0)
    return ticks[keep], trajectory.signals[name][keep]


def estimation_errors(trajectory: HybridTrajectory, parts) -> dict:
    """The EKF's psi errors at the control ticks, in rad and in camera noise standard deviations.

    ``delayed``: the filtered x[k-L] against the true psi at the frame's time (k - L) T, the error
    bounded by 3 sigma after `SETTLE_TIME`; ``compensated``: x[k] (after (33)-(34)) against the
    true psi at k T, what the controller gets. Only ticks where the ball rolls on the outer hoop
    at both times count towards sigma (the psi noise depends on the radius).

    Parameters
    ----------
    trajectory : HybridTrajectory
        The rig run's record, with the signals ``x_hat`` and ``x_delayed`` of `run_rig`.
    parts : dict
        The rig diagram's parts; its ``ekf`` (period, lag, outer-hoop radius) and ``camera`` (psi
        noise) are read.
    """
    ekf, camera = parts["ekf"], parts["camera"]
    T, lag = ekf.period, ekf.lag
    ticks, x_hat = _per_tick(trajectory, "x_hat", T)
    _, x_delayed = _per_tick(trajectory, "x_delayed", T)
    t_now, t_frame = ticks * T, (ticks - lag) * T
    psi = trajectory.column("psi")
    # psi is continuous and piecewise smooth; interpolate (samples are <= 1 ms apart).
    true_now = np.interp(t_now, trajectory.t, psi)
    true_frame = np.interp(t_frame, trajectory.t, psi)
    mode_now = np.interp(t_now, trajectory.t, trajectory.mode)
    mode_frame = np.interp(np.maximum(t_frame, 0.0), trajectory.t, trajectory.mode)
    rolling = (mode_now == Mode.OUTER) & (mode_frame == Mode.OUTER)
    sigma = camera.psi_std(plan_rho := ekf.coeffs[Mode.OUTER].rho)
    out = {"sigma_psi": sigma, "radius": plan_rho, "settle_time": SETTLE_TIME}
    # With a noiseless camera (sigma 0) errors in sigmas are undefined: None, not Infinity.
    in_sigmas = (lambda v: float(v / sigma)) if sigma > 0 else (lambda v: None)
    for name, est, truth, t in (("delayed", x_delayed[:, 2], true_frame, t_frame),
                                ("compensated", x_hat[:, 2], true_now, t_now)):
        use = rolling & (t >= SETTLE_TIME)
        err = (est - truth)[use]
        if err.size == 0:
            out[name] = None
            continue
        out[name] = {"rms": float(np.sqrt(np.mean(err**2))), "max_abs": float(np.max(np.abs(err))),
                     "rms_sigma": in_sigmas(np.sqrt(np.mean(err**2))),
                     "max_sigma": in_sigmas(np.max(np.abs(err))),
                     "fraction_over_3_sigma": (float(np.mean(np.abs(err) > 3 * sigma))
                                               if sigma > 0 else None),
                     "samples": int(err.size)}
    return out


def tracking_error(trajectory: HybridTrajectory, plan) -> dict:
    """RMS and maximum of psi - psi*(t) over the plan's [0, Tf], rad.

    Parameters
    ----------
    trajectory : HybridTrajectory
        The run's record.
    plan : PlannedTrajectory
        The plan tracked; the errors are taken against its ``x_traj`` over [0, ``plan.Tf``].
    """
    t = trajectory.t[trajectory.t <= plan.Tf]
    psi = trajectory.column("psi")[trajectory.t <= plan.Tf]
    nominal = np.array([plan.x_traj.value(ti)[2, 0] for ti in t])
    err = psi - nominal
    return {"psi_rms": float(np.sqrt(np.mean(err**2))), "psi_max_abs": float(np.max(np.abs(err)))}


def lost_ball_summary(trajectory: HybridTrajectory, config: RigConfig) -> dict:
    """The lost-ball stop's record: ``lost_ball_frames`` (the setting), ``motor_stopped`` and
    ``stop_time`` (s, None if it never stopped).

    Parameters
    ----------
    trajectory : HybridTrajectory
        The rig run's record (the signals ``motor_stopped`` and ``stop_time`` when the stop is in
        the diagram).
    config : RigConfig
        The run's configuration (its ``lost_ball_frames``).
    """
    out = {"lost_ball_frames": config.lost_ball_frames, "motor_stopped": False,
           "stop_time": None}
    if "motor_stopped" in trajectory.signals and trajectory.signals["motor_stopped"][-1, 0] > 0.5:
        out.update(motor_stopped=True, stop_time=float(trajectory.signals["stop_time"][-1, 0]))
    return out


def rig_summary(task, plan, trajectory, parts, *, success=None, error=None) -> dict:
    """The ``hardware`` block of the task JSON: outcome, EKF statistics, frames, latency, motor.

    Parameters
    ----------
    task : LoopTask or ThrowTask
        Its ``judge`` decides success (through the full loop), unless ``success`` is given.
    plan : the task's plan
    trajectory : HybridTrajectory or None
    parts : dict
        The parts of `build_rig_diagram`.
    success : callable, optional
        ``success(trajectory) -> (bool, str)``.
    error : str, optional
        Why the run stopped early (a failed run).

    Returns
    -------
    dict
    """
    config = parts["config"]
    ekf, motor = parts["ekf"], parts["motor"]
    block = {"task": task.name, "latency_s": config.latency_s,
             "latency_periods": config.latency_periods, "period_s": config.period,
             "compensate_delay": config.compensate_delay,
             "camera": {"pixel_size_m": config.pixel_size, "pixel_noise_px": config.pixel_noise,
                        "psi_std_outer_rad": psi_noise_std(ekf.coeffs[Mode.OUTER].rho,
                                                           config.pixel_size, config.pixel_noise),
                        "dropout_probability": config.dropout_probability,
                        "outlier_probability": config.outlier_probability, "seed": config.seed,
                        "round_pixels": config.round_pixels,
                        "blackout_s": (list(config.camera_blackout)
                                       if config.camera_blackout is not None else None)},
             "motor": {"time_constant_s": motor.time_constant,
                       "max_acceleration": motor.max_acceleration},
             "drive": {"speed_command": config.speed_command,
                       "max_hoop_speed": config.max_hoop_speed,
                       "landing_speed_match": "landing_matcher" in parts,
                       "balance_design": ("drive" if "drive_balancer" in parts
                                          else "continuous"),
                       "throw_feedforward_lead_s": (config.throw_lead
                                                    if task.leads_feedforward else None)},
             "ekf": {"process_noise": ekf.process_noise, "gate_sigma": ekf.gate,
                     "flight_model": ekf.flight_model, "filter_substeps": ekf.filter_substeps,
                     "compensation_substeps": ekf.compensation_substeps,
                     "motor_time_constant_s": ekf.motor_time_constant}}
    if trajectory is None or error:
        block.update(success=False, failure_reason=error or "no trajectory")
        return block
    if success is not None:
        ok, reason = success(trajectory)
        task_summary = {}
    else:
        ok, reason, task_summary = task.judge(trajectory, plan)
    counts = trajectory.signals["frame_counts"][-1]
    lost = lost_ball_summary(trajectory, config)
    if lost["motor_stopped"]:
        reason = (f"motor stopped at t = {lost['stop_time']:.2f} s after "
                  f"{config.lost_ball_frames} frames without the ball" + (
                      f"; {reason}" if reason else ""))
    block.update(success=bool(ok), failure_reason=reason, task_summary=task_summary,
                 frames={"used": int(counts[0]), "dropped": int(counts[1]),
                         "rejected": int(counts[2]), "used_in_flight": int(counts[3])},
                 estimation=estimation_errors(trajectory, parts),
                 tracking=tracking_error(trajectory, plan),
                 u_motor_max_abs=float(np.max(np.abs(trajectory.signals["u_motor"]))),
                 hoop_speed_max_abs=float(np.max(np.abs(trajectory.column("theta_dot")))),
                 lost_ball=lost,
                 events=[(float(t), Mode(a).name, Mode(b).name) for t, a, b in trajectory.events])
    return block
