"""One trial of the rig's Monte Carlo: the perturbation drawn from its seed, and the rig settings
it gives (camera noise seed, dropped frames, the true plant's parameter mismatch).

The campaigns (`drake_hoop.campaign`) draw these per trial; the rig itself knows nothing of
campaigns.
"""

from __future__ import annotations

import numpy as np

from ...checks import check_integer, check_positive, check_probability
from ..model.params import Hoop, HoopParams, rolling_coefficients
from .config import RigConfig

__all__ = ["draw_perturbation", "perturbed_config"]


def draw_perturbation(seed: int, trial: int, mismatch: float = 0.05,
                      dropout_probability: float = 0.05, calibration: float = 0.0) -> dict:
    """The perturbation of one robustness trial, drawn from ``default_rng((seed, trial))``.

    I, b, Rb and the outer-hoop gravity coefficient c_o of the true plant are scaled by
    independent factors uniform in [1 - mismatch, 1 + mismatch] (``mismatch`` is the relative
    parameter spread); the camera gets its own seed (noise, dropouts) and drops frames with
    ``dropout_probability``. (The c_o factor is drawn last, so that the other draws are those
    of a perturbation of I, b and Rb alone.) With ``calibration`` > 0 the camera's homography
    is also off, drawn after all of those (``calibration_error``: centre errors normal with
    ``calibration`` px standard deviation, a tilt error of ``calibration`` mrad and a scale
    error of ``calibration`` / 1000, both normal); 0 (the default) draws none.

    Parameters
    ----------
    seed : int
        The campaign's seed.
    trial : int
        The trial's index; with ``seed`` it seeds the draw, so each trial's perturbation is
        reproducible on its own.
    mismatch : float, optional
        Relative parameter spread (0.05 by default: factors in [0.95, 1.05]).
    dropout_probability : float, optional
        Probability that the camera drops a frame (0.05 by default).
    calibration : float, optional
        Spread of the homography's error (0 by default: none drawn).
    """
    seed, trial = check_integer("seed", seed), check_integer("trial", trial)
    mismatch = check_positive("mismatch", mismatch, allow_zero=True)
    if mismatch >= 1.0:  # a factor 1 - mismatch must stay positive
        raise ValueError(f"mismatch must be in [0, 1), got {mismatch!r}")
    dropout_probability = check_probability("dropout_probability", dropout_probability)
    calibration = check_positive("calibration", calibration, allow_zero=True)
    rng = np.random.default_rng((seed, trial))
    factors = rng.uniform(1 - mismatch, 1 + mismatch, size=3)
    camera_seed = int(rng.integers(0, 2**31 - 1))
    c_o_factor = float(rng.uniform(1 - mismatch, 1 + mismatch))
    drawn = {"trial": int(trial), "camera_seed": camera_seed,
             "I_factor": float(factors[0]), "b_factor": float(factors[1]),
             "Rb_factor": float(factors[2]), "c_o_factor": c_o_factor,
             "dropout_probability": float(dropout_probability)}
    if calibration > 0:
        centre = rng.normal(0.0, calibration, size=2)
        tilt, scale = rng.normal(0.0, calibration * 1e-3, size=2)
        drawn["calibration_error"] = [float(centre[0]), float(centre[1]), float(tilt),
                                      float(scale)]
    return drawn


def perturbed_config(base: RigConfig, model: HoopParams, p: dict) -> RigConfig:
    """``base`` with the true plant of perturbation ``p`` (a `draw_perturbation` result) around
    ``model``, and its camera seed and frame-drop probability.

    The true c_o is the model's outer gravity coefficient (its ``c_o``, or m g (Ro - Rb))
    times ``p["c_o_factor"]`` (1 if absent). With ``base.truth_spin`` the truth is ``model``
    under that spin model (`HoopParams.with_spin`) before the factors. A drawn
    ``calibration_error`` becomes the camera's.

    Parameters
    ----------
    base : RigConfig
        The configuration to perturb (everything but the true plant, camera seed and dropout
        probability is kept).
    model : HoopParams
        The model the controller is designed on, around which the true plant is drawn.
    p : dict
        A `draw_perturbation` result (``I_factor``, ``b_factor``, ``Rb_factor``, optionally
        ``c_o_factor``, ``camera_seed``, ``dropout_probability``).
    """
    if base.truth_spin is not None:  # the other model's own c_o is the one perturbed
        model = model.with_spin(base.truth_spin)
    c_o = rolling_coefficients(model, Hoop.OUTER).c * p.get("c_o_factor", 1.0)
    truth = model.replace(I=model.I * p["I_factor"], b=model.b * p["b_factor"],
                          Rb=model.Rb * p["Rb_factor"],
                          c_o=c_o if (model.c_o is not None or "c_o_factor" in p) else None)
    config = base.replace(plant_params=truth, seed=p["camera_seed"],
                          dropout_probability=p["dropout_probability"])
    if "calibration_error" in p:
        config = config.replace(calibration_error=tuple(p["calibration_error"]))
    return config
