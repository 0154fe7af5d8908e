"""The files of ``drake-hoop task1|task2|swing`` and of the demo's task stages.

`run_task1_outputs`, `run_swing_outputs` (both through `run_rolling_outputs`) and
`run_task2_outputs` plan, design, run and write; `run_task_rig` adds the ``--loop rig``
block. The command-line names of the tasks, ``task1``, ``task2`` and ``swing``, map to the task
objects in `TASKS`.
"""

from __future__ import annotations

from .cli import stage
from .io import output_dir, save_figure, save_npz, write_json
from ..hoop.analysis.figures import plot_rig, plot_task1, plot_task2
from ..hoop.control.controllers import make_loop_controller
from ..hoop.control.loops import run_throw
from ..hoop.model.params import HoopParams
from ..hoop.rig import RigConfig, run_rig
from ..hoop.control.tasks import LOOP, SWING, THROW

__all__ = ["TASKS", "run_task1_outputs", "run_task2_outputs", "run_task_rig",
           "run_swing_outputs", "run_rolling_outputs", "run_rolling_rig",
           "rig_config_from_args"]

#: The tasks by their command-line names.
TASKS = {"task1": LOOP, "task2": THROW, "swing": SWING}


def _meshcat_hook(enabled: bool):
    """The builder hook attaching Meshcat, or None when it is off."""
    if not enabled:
        return None
    from .live_view import live_meshcat_hook

    return live_meshcat_hook


def _arg(args, name, default):
    """``args.name``, or ``default`` when it is missing or None (0 and False are kept)."""
    value = getattr(args, name, None)
    return default if value is None else value


def _identified(args) -> bool:
    """Whether ``args`` ask for the identified rig (``--rig identified``)."""
    return _arg(args, "rig", "default") == "identified"


def rig_config_from_args(args, **settings) -> RigConfig:
    """The rig loop's `RigConfig` from the optional ``args`` attributes
    ``latency_periods`` (2), ``seed`` (0), ``no_compensation`` (False) and ``dropout`` (0),
    and ``settings``; a latency of 0 stays 0. ``rig == "identified"``: `RigConfig.identified`
    with those.

    Parameters
    ----------
    args : argparse.Namespace or None
        The parsed CLI arguments; missing or None attributes take the defaults above.
    **settings
        Further `RigConfig` settings (e.g. ``plant_params``).
    """
    make = RigConfig.identified if _identified(args) else RigConfig
    return make(latency_periods=_arg(args, "latency_periods", 2), seed=_arg(args, "seed", 0),
                compensate_delay=not _arg(args, "no_compensation", False),
                dropout_probability=float(_arg(args, "dropout", 0.0)), **settings)


def run_task_rig(task_name: str, plan, args, out_dir, *, controller=None,
                 name: str | None = None, label: str | None = None, **settings) -> dict:
    """``drake-hoop task1|task2 --loop rig``: run the rig loop, write its PNG and record.

    Reads the optional ``args`` attributes of `rig_config_from_args`. Writes
    ``<name>.png`` (estimate against truth) and ``<name>.npz`` into ``out_dir``
    (``name``: ``<task>_hardware`` by default).

    Parameters
    ----------
    task_name : {"task1", "task2", "swing"}
        The task (a key of `TASKS`).
    plan : PlannedTrajectory
        The task's plan.
    args : argparse.Namespace or None
        The parsed CLI arguments read by `rig_config_from_args`.
    out_dir : str or Path
        The output folder (created if needed).
    controller : LeafSystem, optional
        A sampled controller instead of the task's (see `build_rig_diagram`).
    name : str, optional
        The files' name without suffix; ``<task>_hardware`` by default.
    label : str, optional
        Names the controller in the figure's title (two runs of one task get two titles).
    **settings
        Further `RigConfig` settings (e.g. ``plant_params``).

    Returns
    -------
    dict
        The `drake_hoop.hoop.rig.judge.rig_summary` block (the task JSON's ``"hardware"``),
        with ``png`` and ``npz`` paths.
    """
    out = output_dir(out_dir)
    config = rig_config_from_args(args, **settings)
    trajectory, summary = run_rig(TASKS[task_name], plan, config, controller=controller)
    summary["task"] = task_name
    summary["config"] = config.describe()
    if trajectory is not None:
        name = name or f"{task_name}_hardware"
        png, npz = out / f"{name}.png", out / f"{name}.npz"
        save_figure(plot_rig(trajectory, summary, plan=plan, controller=label), png, dpi=110)
        save_npz(npz, **trajectory.arrays())
        summary.update(png=str(png), npz=str(npz))
    return summary


def run_rolling_rig(task_name: str, plan, args, out_dir) -> dict:
    """Figure 6 on the rig: the TVLQR and the planned input alone (FF) of a rolling task
    (``task1``, ``swing``) through the rig loop, with the identified rig
    (`HoopParams.identified`) as the true plant.

    Parameters
    ----------
    task_name : {"task1", "swing"}
        The rolling task (a key of `TASKS`).
    plan, args, out_dir
        As in `run_task_rig`: the task's plan, the parsed CLI arguments, the output folder.

    Returns
    -------
    dict
        ``hardware`` (the TVLQR's `rig_summary`) and ``feedforward_hardware`` (the FF run's
        `loop_summary`, the keys of ``feedforward``, with ``success``, ``failure_reason`` and
        its files).
    """
    truth = HoopParams.identified()
    tvlqr = run_task_rig(task_name, plan, args, out_dir, plant_params=truth, label="TVLQR")
    period = rig_config_from_args(args).period
    ff = run_task_rig(task_name, plan, args, out_dir, plant_params=truth,
                           controller=make_loop_controller(plan, feedback=False, period=period),
                           name=f"{task_name}_feedforward_hardware",
                           label="planned input alone (FF)")
    block = dict(ff.get("task_summary") or {})
    block.update(success=ff["success"], failure_reason=ff["failure_reason"],
                 png=ff.get("png"), npz=ff.get("npz"))
    return {"hardware": tvlqr, "feedforward_hardware": block}


def _plan_and_design(task, opts, quick, **plan_options):
    """Plan ``task`` with the command's options and design its controller, one stage each."""
    if _identified(opts.get("args")):
        plan_options = dict(plan_options, params=HoopParams.identified())
    with stage("planning"):
        plan = task.plan(u_max=opts.get("u_max", 100.0), t_max=opts.get("t_max", 3.0),
                         knots=opts.get("knots") or (31 if quick else 51), **plan_options)
    with stage("TVLQR"):
        design = task.design(plan)
    return plan, design


def run_task1_outputs(out_dir, quick: bool = False, **opts) -> dict:
    """Task 1 end to end: plan, TVLQR, FB and FF runs, and their files.

    Writes ``task1.json``, ``task1_plan.npz``, ``task1_feedback.npz``, ``task1_feedforward.npz`` and
    ``task1.png`` (the analogue of the hoop paper's figure 6) into ``out_dir``, printing a
    progress line per stage. With ``loop="rig"`` also `run_task_rig`'s two rig runs
    (``"hardware"`` and ``"feedforward_hardware"`` in task1.json).

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    quick : bool
        Fewer knots (31) for a fast run (notebooks, smoke tests).
    **opts
        ``u_max`` (100), ``t_max`` (3), ``knots`` (51, 31 if quick), ``psi0`` (0.05 rad: the initial
        ball angle of both runs, the paper's perturbed start), ``loops`` (1) and ``direction``
        (-1) of `drake_hoop.hoop.planning.plan_loop`, ``loop`` ("ideal" or "rig"),
        ``meshcat`` (bool), ``args`` (the parsed CLI arguments, handed to the rig loop).

    Returns
    -------
    dict
        ``summary`` (the content of task1.json) and ``files`` (name -> path).
    """
    plan_options = {"loops": opts.pop("loops", 1), "direction": opts.pop("direction", -1)}
    return run_rolling_outputs("task1", out_dir, quick, plan_options, **opts)


def run_swing_outputs(out_dir, amplitude: float, quick: bool = False, **opts) -> dict:
    """The swing end to end, as `run_task1_outputs`: ``swing.json``, ``swing_plan.npz``,
    ``swing_feedback.npz``, ``swing_feedforward.npz`` and ``swing.png``.

    Parameters
    ----------
    out_dir : str or Path
    amplitude : float
        The swing's peak angle, rad (`drake_hoop.hoop.planning.plan_swing`).
    quick : bool
    **opts
        As in `run_task1_outputs` (but ``loops`` and ``direction``).

    Returns
    -------
    dict
        ``summary`` (swing.json) and ``files``.
    """
    return run_rolling_outputs("swing", out_dir, quick, {"amplitude": amplitude}, **opts)


def run_rolling_outputs(task_name: str, out_dir, quick: bool, plan_options: dict, **opts) -> dict:
    """A task on the outer hoop (`TASKS` ``task1`` or ``swing``): plan, TVLQR, FB and FF runs,
    the judge of the FB run against the task's target, and the files ``<task_name>.json``,
    ``<task_name>_plan.npz``, ``<task_name>_feedback.npz``, ``<task_name>_feedforward.npz`` and
    ``<task_name>.png``; ``plan_options`` go to the task's ``plan``, ``opts`` as in
    `run_task1_outputs`.

    Parameters
    ----------
    task_name : {"task1", "swing"}
        The task (a key of `TASKS`).
    out_dir : str or Path
        The output folder (created if needed).
    quick : bool
        Fewer knots (31 instead of 51) for a fast run.
    plan_options : dict
        Keyword arguments of the task's ``plan`` (e.g. ``loops`` and ``direction``, or
        ``amplitude``); also reported as the run's target.
    **opts
        As in `run_task1_outputs`: ``u_max``, ``t_max``, ``knots``, ``psi0`` (0.05 rad),
        ``loop`` (``"ideal"`` or ``"rig"``), ``meshcat``, ``args``.
    """
    out = output_dir(out_dir)
    task = TASKS[task_name]
    psi0 = float(opts.get("psi0", 0.05))
    x0 = [0.0, 0.0, psi0, 0.0]
    plan, design = _plan_and_design(task, opts, quick, **plan_options)
    with stage("simulation (feedback)"):
        fb, fb_summary = task.run(plan, feedback=True, x0=x0, design=design,
                                  builder_hook=_meshcat_hook(opts.get("meshcat", False)))
    with stage("simulation (feedforward)"):
        ff, ff_summary = task.run(plan, feedback=False, x0=x0, design=design)
    success, reason, _ = task.judge(fb, plan)
    summary = {"plan": plan.summary(), "psi0": psi0,
               "target": {**plan_options, "psi": task.psi_target(plan)},
               "feedback": {**fb_summary, "success": success, "failure_reason": reason},
               "feedforward": ff_summary}
    if opts.get("loop", "ideal") == "rig":
        with stage("rig loop (TVLQR and feedforward)"):
            summary.update(run_rolling_rig(task_name, plan, opts.get("args"), out))
    files = {"json": out / f"{task_name}.json", "plan": out / f"{task_name}_plan.npz",
             "feedback": out / f"{task_name}_feedback.npz",
             "feedforward": out / f"{task_name}_feedforward.npz",
             "figure": out / f"{task_name}.png"}
    save_npz(files["plan"], **plan.npz_arrays())
    save_npz(files["feedback"], **fb.arrays())
    save_npz(files["feedforward"], **ff.arrays())
    with stage("figure"):
        save_figure(plot_task1(plan, fb, ff, title=task.title(plan),
                               psi_marks=(task.psi_target(plan),)), files["figure"])
    write_json(files["json"], summary)
    return {"summary": summary, "files": {k: str(v) for k, v in files.items()}}


def run_task2_outputs(out_dir, quick: bool = False, **opts) -> dict:
    """Task 2 end to end: release state, throw plan, closed loop, and their files.

    Writes ``task2.json``, ``task2_plan.npz``, ``task2_closed_loop.npz`` and ``task2.png`` (the
    analogue of the hoop paper's figure 7) into ``out_dir``, printing a progress line per stage.

    Parameters
    ----------
    out_dir : str or Path
    quick : bool
        Fewer knots (31).
    **opts
        ``u_max`` (100), ``t_max`` (3), ``knots`` (51, 31 if quick), ``psi0`` (0: initial ball
        angle), ``t_after_landing`` (5 s of balancing after the predicted landing; 2.5 if quick),
        ``direction`` (+1), ``loop``, ``meshcat``, ``args`` as in `run_task1_outputs`.

    Returns
    -------
    dict
        As `run_task1_outputs`: ``summary`` (task2.json) and ``files``.
    """
    out = output_dir(out_dir)
    psi0 = float(opts.get("psi0", 0.0))
    plan, design = _plan_and_design(THROW, opts, quick, direction=opts.get("direction", 1))
    t_after = float(opts.get("t_after_landing", 2.5 if quick else 5.0))
    with stage("simulation (closed loop)"):
        closed, closed_summary = run_throw(
            plan, x0=[0.0, 0.0, psi0, 0.0], t_final=plan.landing.time + t_after, design=design,
            builder_hook=_meshcat_hook(opts.get("meshcat", False)))
    plan_block = plan.summary()
    summary = {"plan": {k: plan_block[k] for k in plan_block
                        if k not in ("release", "theta_dot_des", "predicted_landing")},
               "release": plan_block["release"], "theta_dot_des": plan.theta_dot_des,
               "predicted_landing": plan_block["predicted_landing"], "psi0": psi0,
               "closed_loop": closed_summary}
    if opts.get("loop", "ideal") == "rig":
        with stage("rig loop"):
            summary["hardware"] = run_task_rig("task2", plan, opts.get("args"), out)
    files = {"json": out / "task2.json", "plan": out / "task2_plan.npz",
             "closed_loop": out / "task2_closed_loop.npz", "figure": out / "task2.png"}
    save_npz(files["plan"], **plan.npz_arrays())
    save_npz(files["closed_loop"], **closed.arrays())
    with stage("figure"):
        save_figure(plot_task2(plan, closed), files["figure"])
    write_json(files["json"], summary)
    return {"summary": summary, "files": {k: str(v) for k, v in files.items()}}
