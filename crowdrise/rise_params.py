"""The rise controller's tunable constants: one table, defined once, passed to the kernels per character.

Every constant that shapes the rise (gains, thresholds, timeouts, reach and lean factors, poses, rates) is a
named entry of :data:`RISE_PARAMETERS` with its unit, default, allowed range and physical meaning. The kernels
read them from ``CrowdModel.rise_params``, an array of shape (character_count, :data:`RISE_PARAMETER_COUNT`), so
characters in one launch can run different values; :class:`RiseParam` (generated from the table) names the
columns on both sides. What is *not* here is fixed on purpose: the body (strength, torque limits, masses), the
world (friction, gravity, solver settings) and the success criteria (the 2 s stood-up hold).

Angles are joint angles in the humanoid's DoF convention (:data:`crowdrise.humanoid.DOF_NAMES`: positive is
flexion / abduction / internal rotation) unless the meaning says otherwise.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

__all__ = [
    "MORPHOLOGY_FEATURES",
    "RISE_PARAMETERS",
    "RISE_PARAMETER_COUNT",
    "RiseParam",
    "RiseParamSet",
    "RiseParamSpec",
    "RiseParams",
    "load_rise_params",
    "morphology_features",
]


@dataclass(frozen=True)
class RiseParamSpec:
    """One tunable constant of the rise controller."""

    name: str
    """Column name (lower case; ``RiseParam.<NAME>`` on the Warp side)."""
    default: float
    """Value of the untuned controller."""
    unit: str
    """SI unit (``1`` for ratios and counts)."""
    lo: float
    """Smallest allowed value."""
    hi: float
    """Largest allowed value."""
    meaning: str
    """What it does, in one line."""


def _p(name, default, unit, lo, hi, meaning):
    return RiseParamSpec(name, float(default), unit, float(lo), float(hi), meaning)


# fmt: off
RISE_PARAMETERS: tuple[RiseParamSpec, ...] = (
    # -- common to the rise
    _p("tired_slowdown", 0.6, "1", 0.0, 0.9, "rise speed lost at full tiredness (speed x (1 - this x tired))"),
    _p("on_side_tilt", 0.7, "1", 0.4, 0.95, "pelvis side axis's vertical component past which a low body lies on its side"),
    _p("on_side_height", 0.4, "1", 0.2, 0.6, "... below this fraction of the standing pelvis height (the attempt ends)"),
    _p("prone_belly", -0.6, "1", -0.95, -0.3, "belly direction's vertical component below which the body lies on its front"),
    _p("knock_speed", 2.0, "m/s", 1.0, 4.0, "CoM speed that ends a roll, push-up or crawl as a fall (rising peaks at ~1.5)"),
    _p("knock_speed_roll_factor", 2.0, "1", 1.0, 3.0, "... times this in the roll, its landing and the push-up"),
    _p("roll_clear", 1.3, "m", 0.5, 3.0, "a standing or lifting pelvis nearer than this on the roll's side blocks it"),
    _p("roll_flip_max", 0.5, "1", 0.0, 0.9, "side-axis tilt up to which the lower side may lead the roll instead"),
    _p("retry_backoff", 0.0, "s", 0.0, 3.0, "a resting body waits this long per failed attempt before the next (piles of retrying bodies)"),
    _p("retry_flip_roll", 0.0, "1", 0.0, 1.0, "above 0.5, every second attempt leads its roll with the other side"),
    # -- phase 0: roll
    _p("roll_timeout", 6.0, "s", 2.0, 12.0, "the roll and the push-up each end the attempt after this long"),
    _p("roll_prep", 1.0, "s", 0.2, 3.0, "roll from the back: time to plant the leading foot before bridging off it"),
    _p("roll_cross", 0.5, "1", 0.1, 0.9, "sine of the pelvis roll at which the leading arm reaches across the body"),
    _p("roll_over", 0.7, "1", 0.2, 0.95, "... and at which the leading leg swings across"),
    _p("roll_prep_hip", 1.0, "rad", 0.0, 2.0, "leading leg while planting the foot: hip flexion"),
    _p("roll_prep_knee", 1.9, "rad", 0.5, 2.4, "... knee flexion"),
    _p("roll_prep_ankle", 0.3, "rad", -0.5, 0.7, "... ankle dorsiflexion"),
    _p("roll_bridge_hip", -0.2, "rad", -0.5, 1.0, "leading leg bridging off its foot: hip flexion"),
    _p("roll_bridge_abduct", -0.2, "rad", -0.5, 0.5, "... hip abduction"),
    _p("roll_bridge_rotate", 0.4, "rad", -0.6, 0.8, "... hip internal rotation"),
    _p("roll_bridge_knee", 1.8, "rad", 0.5, 2.4, "... knee flexion"),
    _p("roll_bridge_ankle", 0.1, "rad", -0.5, 0.7, "... ankle dorsiflexion"),
    _p("roll_across_hip", 1.0, "rad", 0.0, 2.0, "leading leg swinging across the body: hip flexion"),
    _p("roll_across_abduct", -0.4, "rad", -0.6, 0.3, "... hip abduction (negative: across the midline)"),
    _p("roll_across_knee", 0.3, "rad", 0.0, 1.5, "... knee flexion (nearly straight: a bent knee props the body on its side)"),
    _p("roll_press_shoulder", -0.7, "rad", -1.0, 1.0, "leading arm pressing its hand into the ground: shoulder flexion"),
    _p("roll_press_abduct", 0.2, "rad", -0.5, 1.0, "... shoulder abduction"),
    _p("roll_reach_shoulder", 1.5, "rad", 0.5, 2.7, "leading arm reaching across the body: shoulder flexion"),
    _p("roll_reach_abduct", -0.3, "rad", -0.7, 0.5, "... shoulder abduction"),
    _p("roll_low_shoulder", 2.4, "rad", 1.0, 2.7, "the lower arm overhead, out of the way: shoulder flexion"),
    _p("roll_lumbar_twist", 0.35, "rad", 0.0, 0.7, "spine twist toward the far side that decides the roll's direction: lumbar"),
    _p("roll_thorax_twist", 0.4, "rad", 0.0, 0.7, "... thorax"),
    _p("roll_neck_twist", 0.6, "rad", 0.0, 1.2, "... neck"),
    _p("roll_lumbar_flex", 0.3, "rad", -0.3, 0.8, "rounded lower back while rolling"),
    # -- phase 0: roll landing
    _p("roll_land_min", 0.3, "s", 0.0, 1.5, "landed on the front: brace at least this long"),
    _p("roll_land_max", 2.0, "s", 0.5, 5.0, "... and at most this long before the push-up starts anyway"),
    _p("roll_calm_angular", 1.0, "rad/s", 0.2, 4.0, "... the push-up starts once every body turns slower than this"),
    _p("roll_calm_belly", -0.8, "1", -0.98, -0.5, "... and the belly points down at least this much"),
    _p("roll_off_belly", -0.2, "1", -0.6, 0.3, "belly component above which a landing body rolled off its front"),
    _p("brace_lead_shoulder", -0.9, "rad", -1.0, 1.0, "brace, leading arm (palm beside the chest): shoulder flexion"),
    _p("brace_lead_abduct", 0.3, "rad", -0.5, 1.2, "... shoulder abduction"),
    _p("brace_lead_elbow", 1.8, "rad", 0.0, 2.4, "... elbow flexion"),
    _p("brace_low_shoulder", 2.4, "rad", 0.5, 2.7, "brace, lower arm (overhead, a little out): shoulder flexion"),
    _p("brace_low_abduct", 0.4, "rad", -0.5, 1.2, "... shoulder abduction"),
    _p("brace_low_elbow", 0.0, "rad", 0.0, 2.0, "... elbow flexion"),
    _p("brace_hip_abduct", 0.35, "rad", 0.0, 0.7, "brace: legs apart (hip abduction)"),
    _p("brace_knee", 0.2, "rad", 0.0, 1.5, "brace: knee flexion"),
    # -- phase 0: push-up
    _p("push_elbow_back", 1.0, "1", 0.0, 2.0, "push-up elbows point up and back by this weight"),
    _p("push_elbow_flare", 0.5, "1", 0.0, 1.5, "... and out to the side by this weight"),
    _p("push_elbow_out", 0.3, "1", 0.0, 1.0, "any planted arm's elbow points out to the side by this weight"),
    _p("push_hand_out", 0.25, "m", 0.05, 0.5, "palm goal outside the lying shoulder"),
    _p("push_hand_back", 0.15, "m", -0.1, 0.4, "... and behind it"),
    _p("push_hover", 0.12, "m", 0.0, 0.3, "palm height over the ground while still away from its goal"),
    _p("push_hover_span", 0.15, "m", 0.03, 0.5, "... full hover this far from the goal, less nearer"),
    _p("push_swing", 1.2, "s", 0.3, 3.0, "shortest hand swing"),
    _p("push_placed", 0.1, "m", 0.02, 0.3, "palm within this of its target before the push"),
    _p("push_placed_down", 0.25, "m", 0.05, 0.5, "... or on the ground within this of it"),
    _p("push_place_timeout", 2.5, "s", 0.5, 5.0, "... or this long after the swing began"),
    _p("push_arm_ext0", 0.5, "1", 0.2, 0.9, "the push aims the shoulder this fraction of the arm from the palm (hips straight)"),
    _p("push_arm_ext", 0.97, "1", 0.6, 1.0, "... and this once the knees are under the hips"),
    _p("push_hips_from", 0.3, "rad", 0.0, 1.0, "hip flexion at which the arms start to straighten"),
    _p("push_hips_span", 0.8, "rad", 0.2, 2.0, "... fully straight this much more hip flexion later"),
    _p("push_slant_max", 0.8, "1", 0.3, 0.95, "a pushing arm's horizontal slant is at most this fraction of its length"),
    _p("push_chest_up", 0.88, "1", 0.5, 1.0, "the push-up ends with the shoulders this fraction of the arm up"),
    _p("push_chest_timeout", 3.5, "s", 1.0, 8.0, "... or this long after the swing began"),
    _p("push_chest_stall", 0.3, "s", 0.05, 2.0, "... or once the shoulders have not risen for this long"),
    _p("push_chest_stall_up", 0.75, "1", 0.4, 1.0, "... at this fraction of the arm up or more"),
    _p("push_rise_step", 0.01, "m", 0.001, 0.05, "shoulder rise that counts as progress"),
    _p("push_give_up", 1.5, "s", 0.5, 5.0, "a push-up after a roll, chest not up this long after it began, ends the attempt"),
    _p("push_min_time", 0.6, "s", 0.0, 2.0, "the push-up lasts at least this long"),
    _p("push_table_thigh", 0.9, "1", 0.5, 1.1, "hands-and-knees pelvis height: this fraction of the thigh ..."),
    _p("push_table_offset", 0.03, "m", -0.1, 0.15, "... plus this"),
    _p("push_table_reached", 0.8, "1", 0.5, 1.0, "the tuck may start with the pelvis this fraction of that height up"),
    _p("push_pelvis_rate", 0.5, "1", 0.1, 2.0, "the pelvis goal moves at this times the rise speed"),
    _p("push_pelvis_lead", 0.08, "m", 0.02, 0.2, "... at most this far ahead of the pelvis"),
    _p("push_pitch", 1.5708, "rad", 1.0, 2.0, "trunk pitch from vertical on hands and knees (level)"),
    _p("push_pitch_rate", 0.5, "rad/s", 0.1, 2.0, "... approached at this rate"),
    _p("push_legs_out_hip", 0.1, "rad", -0.3, 0.8, "legs out behind while the hands are placed: hip flexion"),
    _p("push_legs_out_knee", 0.3, "rad", 0.0, 1.5, "... knee flexion"),
    _p("push_legs_out_ankle", 0.4, "rad", -0.5, 0.7, "... ankle (toes tucked)"),
    _p("push_knees_hip", 1.45, "rad", 0.8, 2.0, "knees drawn under the hips: hip flexion"),
    _p("push_knees_abduct", 0.12, "rad", -0.2, 0.5, "... hip abduction"),
    _p("push_knees_knee", 1.75, "rad", 1.0, 2.4, "... knee flexion"),
    _p("push_knees_ankle", 0.4, "rad", -0.5, 0.7, "... ankle (toes tucked)"),
    # -- phase 0: tuck
    _p("tuck_time", 20.0, "s", 5.0, 40.0, "step clock at which phase 1 takes over (feet planted where they are)"),
    _p("tuck_yaw_hold", 0.5, "rad", 0.0, 1.5, "the arms turn the trunk back toward its start heading by at most this"),
    _p("tuck_hop_rate", 7.899, "1", 0.0, 20.0, "extra step-clock rate while the CoM is slow"),
    _p("tuck_hop_speed", 0.5, "m/s", 0.1, 1.5, "... slower than this"),
    _p("tuck_t0", 0.398, "s", 0.0, 2.0, "step clock at which the right leg starts"),
    _p("tuck_gap", 0.04, "s", 0.0, 3.0, "... and the left leg, this much later"),
    _p("tuck_swing", 0.975, "s", 0.2, 3.0, "knee up, then foot down, each this long (step clock)"),
    _p("tuck_knees_bear", 1.6, "s", 0.0, 4.0, "step clock until which the knees carry the legs' share of the weight"),
    _p("tuck_kneel_hip", 1.435, "rad", 0.8, 2.2, "kneeling leg: hip flexion"),
    _p("tuck_kneel_knee", 1.836, "rad", 1.0, 2.4, "... knee flexion"),
    _p("tuck_kneel_abduct", 0.12, "rad", -0.2, 0.5, "... hip abduction"),
    _p("tuck_kneel_ankle", 0.4, "rad", -0.5, 0.7, "... ankle"),
    _p("tuck_up_hip", 2.109, "rad", 1.4, 2.5, "knee up and folded: hip flexion"),
    _p("tuck_up_knee", 2.514, "rad", 1.5, 2.6, "... knee flexion"),
    _p("tuck_up_abduct", 0.13, "rad", -0.2, 0.5, "... extra hip abduction (the knee passes outside the trunk)"),
    _p("tuck_up_ankle", -0.1, "rad", -0.5, 0.5, "... ankle change"),
    _p("tuck_up_hip_girth", 2.8, "rad", 0.0, 6.0, "the hip's fold is cut by this per unit of thigh-to-belly clearance over nominal"),
    _p("tuck_clear_nominal", 0.376, "1", 0.3, 0.45, "the nominal body's (thigh radius + abdomen half-depth) / thigh length"),
    _p("tuck_down_hip", 1.975, "rad", 1.2, 2.5, "foot down under the body: hip flexion"),
    _p("tuck_down_knee", 1.958, "rad", 1.2, 2.6, "... knee flexion"),
    _p("tuck_down_ankle", 0.695, "rad", 0.2, 0.9, "... ankle dorsiflexion"),
    _p("tuck_down_abduct", -0.05, "rad", -0.3, 0.3, "... hip abduction change"),
    _p("tuck_down_ankle_from", 0.3, "rad", 0.0, 0.7, "... the ankle's schedule subtracts this before the foot comes down"),
    _p("tuck_arm_ext", 0.944, "1", 0.6, 1.0, "arms straighten to this fraction of their reach as the feet come down"),
    _p("tuck_lumbar", 0.63, "rad", 0.0, 1.0, "rounded back: lumbar flexion"),
    _p("tuck_thorax", 0.634, "rad", 0.0, 1.0, "... thorax flexion"),
    _p("tuck_neck", -0.3, "rad", -0.8, 0.5, "... neck flexion (head up)"),
    _p("tuck_lift_down", 0.5, "1", 0.1, 1.0, "phase 2 starts once the left foot's down schedule is this far ..."),
    _p("tuck_lift_support", -0.03, "m", -0.1, 0.0, "... the CoM this far inside the feet ..."),
    _p("tuck_lift_speed", 0.4, "m/s", 0.1, 1.0, "... and the CoM slower than this"),
    _p("tuck_timeout_extra", 6.0, "s", 1.0, 15.0, "the tuck ends the attempt this long after the roll timeout"),
    _p("tuck_low_pelvis", 0.04, "m", 0.0, 0.15, "... or with the pelvis this close above ankle height"),
    # -- phase 1: crawl
    _p("crawl_timeout", 14.0, "s", 4.0, 30.0, "phase 1 ends the attempt after this long"),
    _p("crawl_ankle_max", 0.436, "rad", 0.2, 0.7, "phase 1's ankle dorsiflexion target at most"),
    _p("crawl_feet_ahead", 0.25, "1", 0.0, 1.0, "feet support point: this fraction of the foot ahead of the ankles"),
    _p("crawl_arm_max", 0.92, "1", 0.6, 1.0, "telescopic arm: longest at this fraction of the arm"),
    _p("crawl_arm_min", 0.35, "1", 0.1, 0.8, "... shortest at this fraction of its longest"),
    _p("crawl_leg_max", 0.97, "1", 0.7, 1.0, "telescopic leg: longest at this fraction of the leg"),
    _p("crawl_leg_min", 0.3, "1", 0.1, 0.7, "... shortest at this fraction of the leg"),
    _p("crawl_height", 0.42, "1", 0.2, 0.8, "point mass height: ankle height plus this fraction of the leg (x style com_height)"),
    _p("crawl_relax", 0.35, "1", 0.05, 1.0, "the model's point mass moves this fraction toward its goal per iteration"),
    _p("crawl_min_height", 0.12, "m", 0.0, 0.4, "... and stays this far above the ankles"),
    _p("crawl_pelvis_lead", 0.07, "m", 0.02, 0.2, "the pelvis goal leads the pelvis by at most this"),
    _p("crawl_shoulder_up", 0.8, "1", 0.4, 1.0, "the trunk pitches so the shoulders sit this fraction of the arm above the hands"),
    _p("crawl_pitch_min", 0.2, "rad", 0.0, 1.0, "... pitch at least this"),
    _p("crawl_pitch_max", 2.0, "rad", 1.2, 2.5, "... at most this"),
    _p("crawl_pitch_rate", 0.4, "rad/s", 0.1, 2.0, "... approached at this rate"),
    _p("crawl_lumbar", 0.35, "rad", 0.0, 0.9, "rounded back: lumbar flexion"),
    _p("crawl_thorax", 0.3, "rad", 0.0, 0.9, "... thorax flexion"),
    _p("crawl_distance_weight", 0.25, "1", 0.0, 1.0, "progress: support distance plus this times the CoM's distance to the feet"),
    _p("crawl_progress", 0.01, "m", 0.001, 0.05, "... a gain of this counts as progress"),
    _p("crawl_stall", 0.35, "s", 0.1, 2.0, "no progress this long: swing the far hand"),
    _p("crawl_settled", 0.03, "m", 0.005, 0.1, "... once the model has settled within this of its command"),
    _p("crawl_near", 0.08, "m", 0.0, 0.3, "... unless the CoM is this close to the feet region"),
    _p("crawl_hand_ahead", 0.12, "m", 0.0, 0.4, "the swung hand lands at least this far ahead of the point mass"),
    _p("crawl_hand_ahead_ratio", 0.5, "1", 0.0, 1.0, "... or this fraction of the old hand's lead"),
    _p("crawl_hand_out", 0.06, "m", -0.1, 0.3, "... and this far outside the shoulder"),
    _p("crawl_swing", 0.35, "s", 0.1, 2.0, "shortest phase-1 hand swing"),
    _p("crawl_lift_support", -0.04, "m", -0.15, 0.0, "phase 2 starts with the CoM this far inside the feet (a palm down)"),
    _p("crawl_lift_speed", 0.3, "m/s", 0.05, 1.0, "... and the CoM slower than this"),
    _p("crawl_low_pelvis", 0.06, "m", 0.0, 0.2, "collapsed: the pelvis this close above ankle height ..."),
    _p("crawl_low_time", 2.0, "s", 0.0, 5.0, "... after this long in phase 1"),
    _p("crawl_belly_up", 0.2, "1", -0.2, 0.8, "rolled off the front: belly component above this"),
    _p("crawl_free_shoulder", 0.1, "rad", -0.5, 1.5, "a free arm: shoulder flexion"),
    _p("crawl_free_abduct", 0.08, "rad", -0.3, 0.8, "... shoulder abduction"),
    _p("crawl_free_elbow", 0.25, "rad", 0.0, 2.0, "... elbow flexion"),
    _p("swing_rate", 2.5, "1", 0.5, 6.0, "a hand swing travels at this times the rise speed"),
    # -- phase 2: lift
    _p("lift_timeout", 6.0, "s", 2.0, 15.0, "phase 2 ends the attempt after this long"),
    _p("lift_rate", 0.8, "1", 0.2, 2.0, "the pelvis rises at this times the rise speed"),
    _p("lift_ki", 1.5, "1/s", 0.0, 5.0, "pelvis shift rate per metre of CoM error (integral)"),
    _p("lift_bias_max", 0.12, "m", 0.0, 0.3, "... at most this far"),
    _p("lift_ki_lean", 3.0, "rad/(m s)", 0.0, 10.0, "extra trunk lean rate per metre of CoM error behind the soles"),
    _p("lift_lean_max", 0.5, "rad", 0.0, 1.0, "... at most this much forward"),
    _p("lift_lean_min", -0.2, "rad", -0.6, 0.0, "... and this much back"),
    _p("lift_kp", 0.8, "1", 0.0, 2.0, "pelvis shift against the CoM error (proportional)"),
    _p("lift_kd", 0.2, "s", 0.0, 1.0, "... and against the CoM velocity"),
    _p("lift_shift_max", 0.04, "m", 0.0, 0.15, "... at most this far"),
    _p("lift_behind_width", 0.05, "m", 0.0, 0.2, "a CoM behind the soles within this sideways may rise too"),
    _p("lift_support", -0.01, "m", -0.1, 0.05, "the pelvis rises with the CoM this far inside the feet ..."),
    _p("lift_error", 0.09, "m", 0.02, 0.3, "... and the CoM this close to the soles' centre"),
    _p("lift_behind_support", -0.025, "m", -0.1, 0.0, "... or behind it, this far inside"),
    _p("lift_ease", 0.15, "m", 0.02, 0.5, "the rise slows over this last height"),
    _p("lift_ease_min", 0.2, "1", 0.05, 1.0, "... to this fraction of its rate at most"),
    _p("lift_lead", 0.06, "m", 0.01, 0.2, "the pelvis goal rises at most this far above the pelvis"),
    _p("lift_lean_gain", 2.0, "rad/m", 0.0, 5.0, "trunk lean per metre of CoM error behind the soles"),
    _p("lift_lean_err_min", -0.2, "rad", -0.6, 0.0, "... at least this"),
    _p("lift_lean_err_max", 0.3, "rad", 0.0, 0.8, "... at most this"),
    _p("lift_pitch_min", -0.1, "rad", -0.4, 0.2, "commanded trunk pitch at least this"),
    _p("lift_pitch_max", 1.4, "rad", 0.8, 2.0, "... at most this"),
    _p("lift_arm_forward", 1.5, "rad", 0.0, 2.5, "arms forward as a counterweight at the start (shoulder flexion)"),
    _p("lift_elbow", 0.2, "rad", 0.0, 1.5, "... elbow flexion"),
    _p("lift_done", 0.85, "1", 0.5, 1.0, "phase 2 hands over to standing at this fraction of the rise ..."),
    _p("lift_done_support", -0.02, "m", -0.1, 0.0, "... with the CoM this far inside the feet"),
    _p("lift_fall_support", 0.15, "m", 0.05, 0.5, "a fall in phase 2: the CoM this far outside every support ..."),
    _p("lift_fall_speed", 0.6, "m/s", 0.2, 2.0, "... moving faster than this"),
    # -- mapping, style layer, support
    _p("yaw_lead", 0.15, "rad", 0.0, 0.6, "the commanded trunk's yaw leads the pelvis's by at most this"),
    _p("neck_look", -0.7, "rad", -1.2, 0.0, "head up: neck flexion per unit sine of the trunk pitch"),
    _p("sway_frequency", 1.7, "rad/s", 0.1, 5.0, "style sway's angular frequency"),
    _p("look_frequency", 0.9, "rad/s", 0.1, 5.0, "style look-around's angular frequency"),
    _p("support_damping", 12.0, "1/s", 0.0, 30.0, "the weight support's CoM damping per m/s of CoM speed"),
    _p("support_damp_max", 9.81, "m/s^2", 0.0, 20.0, "... capped at this acceleration"),
    _p("support_fade", 1.5, "s", 0.0, 4.0, "after standing up, the weight support fades out over this long"),
    # -- standing balance
    _p("balance_pitch_max", 0.4, "rad", 0.1, 0.8, "standing ankle strategy: pitch correction at most"),
    _p("balance_roll_max", 0.3, "rad", 0.1, 0.6, "... roll correction at most"),
    _p("stand_hip", 0.05, "rad", -0.2, 0.4, "standing pose: hip flexion"),
    _p("stand_knee", 0.1, "rad", 0.0, 0.5, "... knee flexion (soft: a locked knee jolts)"),
    _p("stand_ankle", 0.05, "rad", -0.2, 0.3, "... ankle dorsiflexion"),
)
# fmt: on
"""The rise controller's parameters, in column order of ``CrowdModel.rise_params``."""

RISE_PARAMETER_COUNT = len(RISE_PARAMETERS)
"""Columns of ``CrowdModel.rise_params``."""

RiseParam = IntEnum("RiseParam", {spec.name.upper(): i for i, spec in enumerate(RISE_PARAMETERS)})
"""Column index of each parameter (``RiseParam.ROLL_TIMEOUT``), generated from :data:`RISE_PARAMETERS`; usable
inside Warp kernels."""
RiseParam.__doc__ = "Column index of each rise parameter in ``CrowdModel.rise_params`` (generated from the table)."

_SPECS = {spec.name: spec for spec in RISE_PARAMETERS}


class RiseParams(Mapping):
    """One character's rise parameters: the defaults of :data:`RISE_PARAMETERS` with validated overrides.

    A read-only mapping name → value. ``RiseParams(roll_timeout=8.0)`` or ``RiseParams({"roll_timeout": 8.0})``;
    unknown names and values outside a parameter's range raise ``ValueError`` naming both.
    """

    def __init__(self, values: Mapping[str, float] | None = None, /, *, source: str = "RiseParams", **kwargs):
        merged = dict(values or {})
        merged.update(kwargs)
        self._values = {spec.name: spec.default for spec in RISE_PARAMETERS}
        for name, value in merged.items():
            spec = _SPECS.get(name)
            if spec is None:
                raise ValueError(f"{source}: unknown rise parameter {name!r} (see crowdrise.RISE_PARAMETERS)")
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"{source}: {name} = {value!r}: expected a number in [{spec.lo}, {spec.hi}]")
            v = float(value)
            if not (spec.lo <= v <= spec.hi):
                raise ValueError(f"{source}: {name} = {v}: outside its range [{spec.lo}, {spec.hi}] {spec.unit}")
            self._values[name] = v

    @classmethod
    def from_row(cls, row) -> RiseParams:
        """Parameters from one row of ``CrowdModel.rise_params`` (values in column order)."""
        row = np.asarray(row, dtype=np.float64).reshape(-1)
        if row.shape[0] != RISE_PARAMETER_COUNT:
            raise ValueError(f"a rise parameter row has {RISE_PARAMETER_COUNT} values, got {row.shape[0]}")
        return cls({spec.name: float(np.float32(v)) for spec, v in zip(RISE_PARAMETERS, row, strict=True)})

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> RiseParams:
        """Reads a parameter file's ``[rise_params]`` table (see :meth:`RiseParamSet.from_toml`); a file whose
        parameters depend on the body (``[slopes]``) is refused: load it with :func:`load_rise_params`."""
        params = RiseParamSet.from_toml(path)
        if params.slopes:
            raise ValueError(f"{os.fspath(path)}: its parameters depend on the body ([slopes]): use load_rise_params")
        return params.base

    def row(self) -> np.ndarray:
        """Values in column order, float32, shape (RISE_PARAMETER_COUNT,)."""
        return np.array([self._values[spec.name] for spec in RISE_PARAMETERS], dtype=np.float32)

    def changed(self) -> dict[str, float]:
        """The parameters that differ from the defaults (as the kernels see them: in float32)."""
        return {k: v for k, v in self._values.items() if np.float32(v) != np.float32(_SPECS[k].default)}

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"RiseParams({self.changed()!r})"


MORPHOLOGY_FEATURES = (
    # name, what, centre, half span: feature = (value - centre) / half span, so the scenes' range maps to [-1, 1]
    ("height", "standing height / 1.75 m", 1.0, 0.2),
    ("mass", "mass / 70 kg", 1.05, 0.35),
    ("girth", "girth_scale", 1.05, 0.2),
    ("arm", "arm_scale", 1.0, 0.05),
    ("leg", "leg_scale", 1.0, 0.05),
    ("strength", "strength", 1.0, 0.5),
)
"""Normalised body features a tuned parameter may depend on linearly (:class:`RiseParamSet`)."""
FEATURE_NAMES = tuple(f[0] for f in MORPHOLOGY_FEATURES)


def morphology_features(morphology) -> dict[str, float]:
    """The normalised :data:`MORPHOLOGY_FEATURES` of a :class:`~crowdrise.Morphology` (0 for the nominal body's
    scales; ±1 at the edges of the scenes' ranges)."""
    raw = {
        "height": morphology.height / 1.75,
        "mass": morphology.mass / 70.0,
        "girth": morphology.girth_scale,
        "arm": morphology.arm_scale,
        "leg": morphology.leg_scale,
        "strength": morphology.strength,
    }
    return {name: (raw[name] - centre) / half for name, _what, centre, half in MORPHOLOGY_FEATURES}


class RiseParamSet:
    """Rise parameters that may depend on the body: for each parameter, its base value plus a linear term in
    the normalised :data:`MORPHOLOGY_FEATURES`, clamped to the parameter's range. This is what ``crowdrise tune``
    writes and what a scene's ``rise_params`` file holds.

    Args:
        base: Base values (the defaults where not given).
        slopes: parameter name → feature name → change of the parameter per unit of the feature.
        provenance: Where the values came from (commit, device, date, generations, trial seeds, score).
    """

    def __init__(self, base=None, slopes=None, provenance=None, *, source: str = "RiseParamSet"):
        self.base = base if isinstance(base, RiseParams) else RiseParams(base or {}, source=source)
        self.slopes: dict[str, dict[str, float]] = {}
        for name, terms in (slopes or {}).items():
            if name not in _SPECS:
                raise ValueError(f"{source}: slopes: unknown rise parameter {name!r}")
            if not isinstance(terms, Mapping):
                raise ValueError(f"{source}: slopes.{name}: expected a table of feature = slope")
            for feature, value in terms.items():
                if feature not in FEATURE_NAMES:
                    raise ValueError(f"{source}: slopes.{name}: unknown feature {feature!r}; allowed: {', '.join(FEATURE_NAMES)}")
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
                    raise ValueError(f"{source}: slopes.{name}.{feature} = {value!r}: expected a finite number")
            self.slopes[name] = {f: float(v) for f, v in terms.items() if float(v) != 0.0}
        self.provenance = dict(provenance or {})

    def for_morphology(self, morphology) -> RiseParams:
        """The parameters of one body (its features plugged into the linear terms, clamped to the ranges)."""
        if not self.slopes:
            return self.base
        x = morphology_features(morphology)
        values = dict(self.base)
        for name, terms in self.slopes.items():
            spec = _SPECS[name]
            v = values[name] + sum(k * x[f] for f, k in terms.items())
            values[name] = min(max(v, spec.lo), spec.hi)
        return RiseParams(values)

    def rows(self, morphologies) -> np.ndarray:
        """The parameter rows of many bodies at once (``for_morphology`` per body, vectorised), float32, shape
        (len(morphologies), RISE_PARAMETER_COUNT)."""
        base = np.array([self.base[spec.name] for spec in RISE_PARAMETERS], dtype=np.float64)
        rows = np.tile(base, (len(morphologies), 1))
        if self.slopes and len(morphologies):
            feats = [morphology_features(m) for m in morphologies]
            x = {f: np.array([d[f] for d in feats]) for f in FEATURE_NAMES}
            for name, terms in self.slopes.items():
                spec = _SPECS[name]
                k = RiseParam[name.upper()]
                v = rows[:, k] + sum(slope * x[f] for f, slope in terms.items())
                rows[:, k] = np.clip(v, spec.lo, spec.hi)
        return rows.astype(np.float32)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> RiseParamSet:
        """Reads a parameter file: ``[rise_params]`` (name = value), optional ``[slopes.<name>]`` (feature =
        slope) and ``[provenance]``. Unknown names and out-of-range values fail naming the file and the key."""
        path = os.fspath(path)
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise ValueError(f"{path}: cannot read rise parameters: {e}") from e
        unknown = set(data) - {"rise_params", "slopes", "provenance"}
        if unknown:
            raise ValueError(f"{path}: unknown table(s) {sorted(unknown)}; allowed: rise_params, slopes, provenance")
        base = data.get("rise_params", {})
        if not isinstance(base, dict):
            raise ValueError(f"{path}: rise_params must be a table")
        return cls(
            RiseParams(base, source=f"{path}: [rise_params]"),
            data.get("slopes", {}),
            data.get("provenance", {}),
            source=path,
        )

    def to_toml(self) -> str:
        """The set as a parameter file's text (the changed base values, every slope, the provenance)."""
        lines = []
        if self.provenance:
            lines.append("[provenance]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in self.provenance.items()]
            lines.append("")
        lines.append("[rise_params]")
        for name, value in self.base.changed().items():
            spec = _SPECS[name]
            lines.append(f"{name} = {_toml_value(value)}  # {spec.unit}, default {spec.default:g}: {spec.meaning}")
        for name, terms in self.slopes.items():
            if terms:
                lines += ["", f"[slopes.{name}]"] + [f"{f} = {_toml_value(k)}" for f, k in terms.items()]
        return "\n".join(lines) + "\n"

    def __repr__(self) -> str:
        return f"RiseParamSet(base={self.base.changed()!r}, slopes={self.slopes!r})"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


TUNED_FILE = os.path.join(os.path.dirname(__file__), "data", "rise_params.toml")
"""The tuned parameter set the package ships (``rise_params = "tuned"``)."""


def load_rise_params(spec: str | os.PathLike | None = None, *, relative_to: str | None = None) -> RiseParamSet:
    """The parameter set a name or file selects: ``"tuned"`` (or None: the packaged tuned set, the default),
    ``"untuned"`` (the table's defaults), or a TOML file (a relative path is taken from ``relative_to``)."""
    if spec is None or spec == "tuned":
        return RiseParamSet.from_toml(TUNED_FILE) if os.path.exists(TUNED_FILE) else RiseParamSet()
    if spec == "untuned":
        return RiseParamSet()
    path = os.fspath(spec)
    if relative_to and not os.path.isabs(path):
        path = os.path.join(relative_to, path)
    return RiseParamSet.from_toml(path)
