"""The trial functions: the only part of the campaigns that calls the hoop and juggler libraries.

`trial_inputs` draws a trial's inputs from (settings, index); `run_trial` runs it and returns its
row. The calls into the other libraries are all here:

- hoop rig: ``RigConfig``, ``run_rig``, ``draw_perturbation``, ``perturbed_config``,
  the plan shipping helpers ``portable_plan`` / ``restore_plan`` (Drake trajectories do not
  pickle), and the task objects named by the settings' ``"task1"`` / ``"task2"``;
- juggler: ``JugglerSetup``, ``run_juggler``, ``run_summary``.
"""

from __future__ import annotations

import dataclasses
import time
import uuid

from .settings import CampaignSettings, trial_seed

__all__ = [
    "INPUT_COLUMNS",
    "OUTPUT_COLUMNS",
    "CONTROLLED_HARDWARE_SETTINGS",
    "trial_inputs",
    "prepare_context",
    "run_trial",
    "rig_overrides",
    "hoop_task",
]

#: The inputs of a trial, per kind (columns of the table after the common ones).
_RIG_INPUTS = ["task", "latency_periods", "compensate_delay", "replicate", "camera_seed",
               "I_factor", "b_factor", "Rb_factor", "c_o_factor", "dropout_probability"]
INPUT_COLUMNS = {"robustness": _RIG_INPUTS, "latency": _RIG_INPUTS,
                 "spread": ["spread"] + _RIG_INPUTS,
                 "juggle": ["period", "replicate", "juggler_seed", "layer", "juggle_periods"]}

#: What a trial measures besides success, per kind.
_RIG_OUTPUTS = ["tracking_psi_rms", "frames_dropped", "frames_rejected"]
OUTPUT_COLUMNS = {"robustness": _RIG_OUTPUTS, "latency": _RIG_OUTPUTS, "spread": _RIG_OUTPUTS,
                  "juggle": ["tracking_from_impact", "max_timing_error_s", "max_speed_error_m_s",
                             "n_impacts"]}

#: `RigConfig` settings each trial sets itself (not allowed in ``settings.hardware``).
CONTROLLED_HARDWARE_SETTINGS = ("latency_periods", "compensate_delay", "seed",
                                "dropout_probability", "plant_params")


def trial_inputs(settings: CampaignSettings, index: int) -> dict:
    """The inputs of trial ``index``: its sweep point, replicate and random draws.

    Rig kinds draw `draw_perturbation` ``(seed, replicate)`` (with the point's spread, or
    ``mismatch``); juggle draws the noise seed from `trial_seed`.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign.
    index : int
        The trial's index, in [0, ``settings.total_trials``); trials cycle through the sweep points.
    """
    number, replicate = settings.point_of(index)
    point = settings.points()[number]
    if settings.kind == "juggle":
        state = trial_seed(settings.seed, replicate).generate_state(1)[0]
        return {"period": point["period"], "replicate": replicate,
                "juggler_seed": int(state & 0x7FFFFFFF), "layer": settings.layer,
                "juggle_periods": settings.juggle_periods}
    from ..hoop.rig.perturbation import draw_perturbation

    spread = point.get("spread", settings.mismatch)
    drawn = draw_perturbation(settings.seed, replicate, spread, settings.dropout_probability,
                              settings.calibration)
    inputs = {"spread": spread} if settings.kind == "spread" else {}
    inputs.update(task=settings.task,
                  latency_periods=point.get("latency_periods", settings.latency_periods),
                  compensate_delay=point.get("compensate_delay", settings.compensate_delay),
                  replicate=replicate)
    inputs.update({k: drawn[k] for k in ("camera_seed", "I_factor", "b_factor", "Rb_factor",
                                         "c_o_factor", "dropout_probability",
                                         "calibration_error") if k in drawn})
    return inputs


def hoop_task(name: str):
    """The hoop task object a campaign's ``task`` setting names (``"task1"``: the loop,
    ``"task2"``: the throw)."""
    from ..hoop.control.tasks import LOOP, THROW

    return {"task1": LOOP, "task2": THROW}[name]


def rig_overrides(config) -> dict:
    """The settings of a `RigConfig` that differ from its defaults, less those each trial
    sets itself (`CONTROLLED_HARDWARE_SETTINGS`), as ``CampaignSettings.hardware``."""
    from ..hoop.rig.config import RigConfig

    default = RigConfig().describe()
    return {k: v for k, v in config.describe().items()
            if k not in CONTROLLED_HARDWARE_SETTINGS and v != default[k]}


def _base_config(settings: CampaignSettings):
    from ..hoop.rig.config import RigConfig

    fixed = sorted(set(settings.hardware) & set(CONTROLLED_HARDWARE_SETTINGS))
    if fixed:
        raise ValueError(f"hardware must not set {fixed}: each trial sets them")
    try:
        return RigConfig(**settings.hardware)
    except TypeError:
        allowed = sorted(f.name for f in dataclasses.fields(RigConfig))
        raise ValueError(f"hardware holds settings RigConfig does not have: "
                         f"{sorted(settings.hardware)}; allowed: {allowed}") from None


def prepare_context(settings: CampaignSettings, plan=None) -> dict:
    """What every trial of a rig campaign shares, ready to ship to the workers: the task's plan
    (planned here with its defaults unless given) as plain data. Juggle needs none.

    Parameters
    ----------
    settings : CampaignSettings
        The campaign (its kind, task and rig settings).
    plan : PlannedTrajectory, optional
        The task's plan; planned here with the task's defaults if None (the default).

    Raises
    ------
    ValueError
        If ``settings.hardware`` is not a valid set of `RigConfig` settings.
    """
    if not settings.rig:
        return {"key": None}
    from .plans import portable_plan

    _base_config(settings)
    plan = plan if plan is not None else hoop_task(settings.task).plan(
        params=settings.model_params())
    return {"key": uuid.uuid4().hex, "plan": portable_plan(plan)}


_PLANS: dict = {}


def _plan(context):
    """The context's plan as Drake objects, restored once per process."""
    from .plans import restore_plan

    key = context["key"]
    if key not in _PLANS:
        if len(_PLANS) > 4:
            _PLANS.clear()
        _PLANS[key] = restore_plan(context["plan"])
    return _PLANS[key]


def _rig_outcome(settings, inputs, context):
    from ..hoop.rig.loop import run_rig
    from ..hoop.rig.perturbation import perturbed_config

    plan = _plan(context)
    config = _base_config(settings).replace(latency_periods=inputs["latency_periods"],
                                            compensate_delay=inputs["compensate_delay"])
    config = perturbed_config(config, plan.params, inputs)
    _, s = run_rig(hoop_task(inputs["task"]), plan, config)
    return s["success"], s["failure_reason"], {
        "tracking_psi_rms": s.get("tracking", {}).get("psi_rms"),
        "frames_dropped": s.get("frames", {}).get("dropped"),
        "frames_rejected": s.get("frames", {}).get("rejected")}


def _juggle_outcome(settings, inputs, context):
    from ..juggler import JugglerSetup, run_juggler, run_summary

    setup = JugglerSetup(period=inputs["period"], layer=inputs["layer"],
                         seed=inputs["juggler_seed"])
    s = run_summary(run_juggler(setup, n_periods=inputs["juggle_periods"]))
    tracking = s["tracking_from_impact"]
    outputs = {"tracking_from_impact": tracking,
               "max_timing_error_s": s["max_abs_timing_error_from_third_s"],
               "max_speed_error_m_s": s["max_abs_speed_error_from_third_m_s"],
               "n_impacts": s["n_impacts"]}
    if tracking is None:
        return False, f"never tracked within {s['bounds']} ({s['n_impacts']} impacts)", outputs
    if not s["piston_inside_stroke"]:
        return False, f"piston left its stroke: range {s['piston_range_m']} m", outputs
    return True, "", outputs


def run_trial(settings: CampaignSettings, index: int, context: dict) -> dict:
    """Run trial ``index`` of the campaign; a trial that raises is a failed row with its error.

    Parameters
    ----------
    settings : CampaignSettings
    index : int
        The trial, 0 <= index < ``settings.total_trials``.
    context : dict
        `prepare_context`'s result.

    Returns
    -------
    dict
        ``trial``, ``success``, ``failure_reason``, ``wall_s``, the inputs (`INPUT_COLUMNS`) and
        the outputs (`OUTPUT_COLUMNS`, None where the trial stopped before them).
    """
    start = time.perf_counter()
    inputs = trial_inputs(settings, index)
    outputs = dict.fromkeys(OUTPUT_COLUMNS[settings.kind])
    try:
        outcome = _juggle_outcome if settings.kind == "juggle" else _rig_outcome
        success, reason, measured = outcome(settings, inputs, context)
        outputs.update(measured)
    except Exception as err:  # noqa: BLE001 - a trial that raises is a failed trial, said so
        success, reason = False, f"{type(err).__name__}: {err}"
    return {"trial": int(index), "success": bool(success),
            "failure_reason": " ".join(str(reason).split())[:500],
            "wall_s": time.perf_counter() - start, **inputs, **outputs}
