"""Physical constants, effect switches and presets of the virtual lab.

Every constant the simulation uses lives in :data:`DEFAULT_PARAMETERS` (units in the
names). ``--randomize`` redraws each of them from :data:`RANDOM_RANGES` (uniform, or
log-uniform where marked). Effects are named switches with a strength
(0 = off, 1 = default strength, other values scale the effect); see
``docs/virtual-lab.md`` for what each one does.
"""

from __future__ import annotations

import numpy as np

from threep_analysis.units import weight_mN

EFFECTS: dict[str, float] = {
    "claw_slip": 1.0,  # stochastic claw engagement: asperity strength spread and search distance
    "transmission_compliance": 1.0,  # flexure compliance: L_eff = L (1 - 0.4 s)
    "amplitude_rolloff": 0.0,  # actuator low-pass: corner frequency = rolloff_corner_hz / s
    "body_resonance": 1.0,  # vertical excitation of the 50 Hz body mode (pin angle + inertia) and the foot mode
    "wall_contact": 1.0,  # tunnel wall collisions and rubbing
    "velocity_drag": 0.0,  # resistance growing with speed
}
"""Default effect strengths (0 = off)."""

EFFECT_STRENGTH_MAX: dict[str, float] = {name: 10.0 for name in EFFECTS} | {
    "transmission_compliance": 2.0,
}
"""Largest accepted strength of each effect (the smallest is 0 = off). Ten times the
default scale; ``transmission_compliance`` stops at 2 (L_eff = L (1 - 0.4 s) = 0.2 L),
since at 2.5 the effective link length would vanish."""

DEFAULT_PARAMETERS: dict[str, float] = {
    # body
    "mass_mg": 500.0,
    "body_length_mm": 18.0,
    "vertical_mode_hz": 50.0,
    "vertical_damping_ratio": 0.04,
    "claw_load_share": 0.3,  # fraction of the normal load on each claw pair (skid: the rest)
    # transmission (eqs. 1-3)
    "link_length_mm": 5.0,
    "alpha0_deg": 10.0,
    "input_swing_um": 500.0,  # full input swing from rest (actuator +-250 um about mid-stroke)
    "foot_lever_gain": 1.48,  # folded feet: pin-tip motion / transmission output
    "compliance_length_loss": 0.4,  # L_eff = L (1 - loss * strength)
    "rolloff_corner_hz": 250.0,  # at amplitude_rolloff strength 1
    "rolloff_damping_ratio": 0.7,
    "claw_offset_mm": 7.0,  # claw pair distance from the body centre at rest
    # contacts
    "mu_skid": 0.33,  # chassis skid Coulomb friction
    "mu_claw_forward": 0.33,  # claws sliding forward (away from the body)
    "pin_stiffness_mN_per_mm": 600.0,  # hold compliance: pin + cardstock foot + fibre (2000 before LAB 7)
    "pin_damping_ratio": 0.3,
    "hold_forward_ratio": 0.0,  # a caught pin pulled forward brakes up to this x its hold (0: released)
    "asperity_strength_mN": 12.4,  # median holding strength per claw pair, nominal load, slow rate
    "asperity_strength_cv": 0.12,  # lognormal spread (scaled by claw_slip)
    "asperity_spacing_mm": 1.4,  # mean search distance to the next asperity (exponential)
    "reversal_search_ratio": 1.0,  # search after a stroke reversal / asperity spacing (mean, exponential)
    "rate_strengthening": 2.8,  # H (1 + k ln(1 + rate / rate_ref)) (Bell-Evans-like)
    "rate_ref_mN_s": 4800.0,
    "kinetic_ratio": 0.1,  # ploughing force / median holding strength while slipping backward
    "plough_strengthening": 0.64,
    "plough_speed_ref_mm_s": 30.0,  # ploughing strengthens as 1 + k ln(1 + |u| / this)
    "forward_impact_drag_mN_s2_per_mm2": 6.0e-6,  # pins hitting asperities sliding forward
    "backward_impact_drag_mN_s2_per_mm2": 3.8e-5,  # pins ploughing fibres backward (~u^2)
    "catch_skip_speed_mm_s": 2000.0,  # fast pins skip: catch probability x 1 / (1 + (|u| / this)^4)
    "pin_vertical_coupling": 0.03,  # vertical force per unit claw force (pin angle)
    "inertial_coupling_mg": 12.0,  # effective moving mass coupling output accel to vertical
    "catch_min_load_ratio": 0.3,  # a pin cannot catch below this fraction of its static load
    "landing_friction": 7.5,  # forward speed lost per unit touchdown speed after a bounce
    "landing_search_mm": 0.7,  # extra search distance after touchdown at 30 mm/s
    "foot_load_coupling_mg": -0.23,  # folded-foot modal mass: claw load -/+ this * w_f^2 y
    "foot_mode_hz": 177.0,  # vertical mode of the folded cardstock feet
    "foot_damping_ratio": 0.39,
    "fibre_slope_median": 0.43,  # hooking: catch probability x 1 / (1 + (|w| / (this |u|))^shape),
    "fibre_slope_shape": 2.1,  # w = foot-mode pin-tip speed (fibre slopes log-logistic; larger = narrower)
    "catch_kick_ratio": 0.008,  # vertical body speed kick per unit claw catch speed
    "deterministic_rate_mN_s": 3e4,  # claw_slip off: pins hold H0 (1 + k ln(1 + this/ref))
    # walls (tunnel)
    "wall_collision_rate_per_mm": 0.08,
    "wall_collision_speed_loss": 0.25,
    "wall_rub_force_mN": 1.0,
    "wall_rub_length_mm": 2.0,
    # drag
    "velocity_drag_mN_per_mm_s": 0.01,
    # free-run heading drift
    "heading_curvature_sd_per_mm": 0.004,
    "heading_correlation_mm": 25.0,
    # instruments
    "wire_stiffness_mN_per_mm": 200.0,  # self-pull: short wire to the fixed sensor
    "drag_wire_stiffness_mN_per_mm": 1000.0,  # drag: wire + sensor on the stage (1200 before LAB 6: sub-peaks)
    "wire_damping_ratio": 0.5,  # wire + sensor mount damping (robot mass on the wire)
    "stage_speed_mm_s": 2.3,
    "force_noise_sd_mN": 0.12,
    "force_drift_mN": 0.3,
    "pixel_noise_px": 0.4,
    "dropout_rate_per_frame": 0.003,
    "dropout_mean_frames": 4.0,
    "bench_mm_per_px": 0.005,
}
"""Default physical and instrument constants (units in the names)."""

RANDOM_RANGES: dict[str, tuple[float, float, str]] = {
    "mass_mg": (420.0, 580.0, "lin"),
    "body_length_mm": (16.0, 20.0, "lin"),
    "vertical_mode_hz": (40.0, 60.0, "lin"),
    "vertical_damping_ratio": (0.03, 0.1, "log"),
    "claw_load_share": (0.25, 0.35, "lin"),
    "link_length_mm": (4.8, 5.2, "lin"),
    "alpha0_deg": (8.0, 12.0, "lin"),
    "input_swing_um": (440.0, 520.0, "lin"),
    "foot_lever_gain": (1.3, 1.65, "lin"),
    "catch_kick_ratio": (0.006, 0.01, "log"),
    "deterministic_rate_mN_s": (1e4, 1e5, "log"),
    "compliance_length_loss": (0.3, 0.5, "lin"),
    "rolloff_corner_hz": (180.0, 350.0, "lin"),
    "rolloff_damping_ratio": (0.5, 0.9, "lin"),
    "claw_offset_mm": (6.0, 8.0, "lin"),
    "mu_skid": (0.25, 0.4, "lin"),
    "mu_claw_forward": (0.25, 0.4, "lin"),
    "pin_stiffness_mN_per_mm": (450.0, 800.0, "log"),
    "pin_damping_ratio": (0.2, 0.5, "lin"),
    # mechanisms off in LAB 7 (docs/virtual-lab.md, "Within-cycle gait"): fixed, no draw
    "hold_forward_ratio": (0.0, 0.0, "lin"),
    "reversal_search_ratio": (1.0, 1.0, "lin"),
    "asperity_strength_mN": (11.0, 14.0, "lin"),
    "asperity_strength_cv": (0.08, 0.16, "lin"),
    "asperity_spacing_mm": (1.0, 2.0, "log"),
    "rate_strengthening": (2.4, 3.2, "lin"),
    "rate_ref_mN_s": (3200.0, 7200.0, "log"),
    "kinetic_ratio": (0.08, 0.12, "lin"),
    "plough_strengthening": (0.4, 0.9, "lin"),
    "plough_speed_ref_mm_s": (15.0, 60.0, "log"),
    "forward_impact_drag_mN_s2_per_mm2": (5.0e-6, 7.8e-6, "log"),
    "backward_impact_drag_mN_s2_per_mm2": (3.0e-5, 4.8e-5, "log"),
    "catch_skip_speed_mm_s": (1500.0, 2700.0, "log"),
    "pin_vertical_coupling": (0.0, 0.06, "lin"),
    "inertial_coupling_mg": (9.0, 15.0, "lin"),
    "catch_min_load_ratio": (0.2, 0.4, "lin"),
    "landing_friction": (6.0, 9.0, "lin"),
    "landing_search_mm": (0.55, 0.85, "lin"),
    "foot_load_coupling_mg": (-0.3, -0.16, "lin"),
    "foot_mode_hz": (160.0, 195.0, "lin"),
    "foot_damping_ratio": (0.3, 0.5, "lin"),
    "fibre_slope_median": (0.35, 0.52, "lin"),
    "fibre_slope_shape": (1.6, 2.6, "lin"),
    "wall_collision_rate_per_mm": (0.04, 0.15, "log"),
    "wall_collision_speed_loss": (0.15, 0.35, "lin"),
    "wall_rub_force_mN": (0.6, 1.5, "lin"),
    "wall_rub_length_mm": (1.0, 4.0, "lin"),
    "velocity_drag_mN_per_mm_s": (0.005, 0.02, "log"),
    "heading_curvature_sd_per_mm": (0.002, 0.008, "log"),
    "heading_correlation_mm": (15.0, 40.0, "lin"),
    "wire_stiffness_mN_per_mm": (120.0, 300.0, "log"),
    "drag_wire_stiffness_mN_per_mm": (800.0, 1800.0, "log"),
    "wire_damping_ratio": (0.3, 0.8, "lin"),
    "stage_speed_mm_s": (2.2, 2.4, "lin"),
    "force_noise_sd_mN": (0.06, 0.25, "log"),
    "force_drift_mN": (0.0, 0.6, "lin"),
    "pixel_noise_px": (0.3, 0.5, "lin"),
    "dropout_rate_per_frame": (0.001, 0.006, "log"),
    "dropout_mean_frames": (2.0, 6.0, "lin"),
    "bench_mm_per_px": (0.004, 0.006, "lin"),
}
"""Ranges ``(low, high, 'lin'|'log')`` that ``--randomize`` draws every constant from; a
range with ``low == high`` fixes the constant and draws nothing (the other draws do not
move)."""

PRESETS: dict[str, dict] = {
    "paper": {
        # dip truth: truth-only full-amplitude runs per frequency and setup: pilot_runs
        # runs, then as many as a relative s.e. of rel_se needs, within max_steps steps
        "dip_ensemble_pilot_runs": 8,
        "dip_ensemble_max_steps": 800000,
        "dip_ensemble_rel_se": 0.01,
        "dip_ensemble_cycles": 20,
        "dip_ensemble_warmup_cycles": 10,
        "loc_frequencies_hz": list(range(10, 251, 10)),
        "loc_conditions": [("tunnel", 1.0), ("tunnel", 0.5), ("free", 1.0)],
        "loc_trials": 3,
        "loc_cycles": 40,
        "warmup_cycles": 15,
        "xyzpts_every": 3,  # every 3rd locomotion trial is handed over as xyzpts
        "drag_trials": 3,
        "drag_duration_s": 20.0,
        "drag_rate_hz": 500.0,
        "self_pull_trials": 3,
        "self_pull_duration_s": 3.0,
        "self_pull_rate_hz": 5000.0,
        "self_pull_frequency_hz": 80.0,
        "stopping_speeds_mm_s": [80.0, 110.0, 140.0, 170.0, 200.0],
        "stopping_rate_hz": 2000.0,
        "bench_amplitudes": [1.0, 0.6],
        "bench_frequency_hz": 20.0,
        "bench_cycles": 5,
        "sweep_frequencies_hz": list(range(10, 251, 10)),
        "sweep_cycles": 20,
    },
    "quick": {
        # dip truth: truth-only full-amplitude runs per frequency and setup: pilot_runs
        # runs, then as many as a relative s.e. of rel_se needs, within max_steps steps
        "dip_ensemble_pilot_runs": 6,
        "dip_ensemble_max_steps": 400000,
        "dip_ensemble_rel_se": 0.03,
        "dip_ensemble_cycles": 12,
        "dip_ensemble_warmup_cycles": 8,
        "loc_frequencies_hz": [10, 30, 50, 80, 120, 170, 250],
        "loc_conditions": [("tunnel", 1.0), ("tunnel", 0.5), ("free", 1.0)],
        "loc_trials": 2,
        "loc_cycles": 20,
        "warmup_cycles": 12,
        "xyzpts_every": 2,
        "drag_trials": 1,
        "drag_duration_s": 8.0,
        "drag_rate_hz": 500.0,
        "self_pull_trials": 1,
        "self_pull_duration_s": 1.0,
        "self_pull_rate_hz": 5000.0,
        "self_pull_frequency_hz": 80.0,
        "stopping_speeds_mm_s": [90.0, 160.0],
        "stopping_rate_hz": 2000.0,
        "bench_amplitudes": [1.0],
        "bench_frequency_hz": 20.0,
        "bench_cycles": 3,
        "sweep_frequencies_hz": [10, 50, 100, 150, 200, 250],
        "sweep_cycles": 10,
    },
    # the gap-diagnosis benchmark's datasets (threep gap benchmark): 13 locomotion
    # frequencies (20 Hz steps), 2 short trials, minimal friction/transmission tests
    "gap_bench": {
        # dip truth: truth-only full-amplitude runs per frequency and setup: pilot_runs
        # runs, then as many as a relative s.e. of rel_se needs, within max_steps steps
        "dip_ensemble_pilot_runs": 6,
        "dip_ensemble_max_steps": 150000,
        "dip_ensemble_rel_se": 0.02,
        "dip_ensemble_cycles": 15,
        "dip_ensemble_warmup_cycles": 8,
        "loc_frequencies_hz": list(range(10, 251, 20)),
        "loc_conditions": [("tunnel", 1.0), ("tunnel", 0.5), ("free", 1.0)],
        "loc_trials": 2,
        "loc_cycles": 20,
        "warmup_cycles": 10,
        "xyzpts_every": 3,
        "drag_trials": 1,
        "drag_duration_s": 6.0,
        "drag_rate_hz": 500.0,
        "self_pull_trials": 1,
        "self_pull_duration_s": 0.5,
        "self_pull_rate_hz": 5000.0,
        "self_pull_frequency_hz": 80.0,
        "stopping_speeds_mm_s": [150.0, 250.0],
        "stopping_rate_hz": 2000.0,
        "bench_amplitudes": [1.0],
        "bench_frequency_hz": 20.0,
        "bench_cycles": 3,
        "sweep_frequencies_hz": list(range(10, 251, 30)),
        "sweep_cycles": 10,
    },
}
"""Experiment plans: which trials each preset generates and how long they are."""
# the gap benchmark with the paper's protocol on 13 frequencies: 3 trials per condition
# (paper: >= 3), 30 cycles, five stopping speeds, three self-pulls, two bench amplitudes
PRESETS["gap_protocol"] = {
    **PRESETS["gap_bench"],
    "loc_trials": 3,
    "loc_cycles": 30,
    "warmup_cycles": 12,
    "drag_trials": 2,
    "self_pull_trials": 3,
    "self_pull_duration_s": 1.0,
    "stopping_speeds_mm_s": [80.0, 130.0, 180.0, 230.0, 280.0],
    "bench_amplitudes": [1.0, 0.6],
    "bench_cycles": 5,
    "sweep_frequencies_hz": list(range(10, 251, 20)),
}

# the default tests' 3-dataset gap benchmark: gap_bench with 6 frequencies, short trials
PRESETS["gap_tiny"] = {
    **PRESETS["gap_bench"],
    "loc_frequencies_hz": [20, 60, 100, 140, 180, 220],
    "loc_cycles": 10,
    "warmup_cycles": 8,
    "drag_duration_s": 3.0,
    "self_pull_duration_s": 0.3,
    "sweep_frequencies_hz": [10, 60, 110, 160, 210, 250],
    "sweep_cycles": 6,
}


def resolve_effects(effects: dict[str, float] | None) -> dict[str, float]:
    """Default strengths overridden by ``effects``; unknown names raise ``ValueError``."""
    out = dict(EFFECTS)
    for name, value in (effects or {}).items():
        if name not in EFFECTS:
            raise ValueError(f"unknown effect {name!r}; known: {', '.join(sorted(EFFECTS))}")
        v = float(value)
        hi = EFFECT_STRENGTH_MAX[name]
        if not np.isfinite(v) or v < 0 or v > hi:
            raise ValueError(f"effect {name!r}: strength must be a number in [0, {hi:g}], "
                             f"got {value}")
        out[name] = v
    return out


def draw_parameters(rng: np.random.Generator | None) -> dict[str, float]:
    """Default constants, or (with an ``rng``) every constant drawn from its range."""
    p = dict(DEFAULT_PARAMETERS)
    if rng is not None:
        for name in sorted(RANDOM_RANGES):
            lo, hi, kind = RANDOM_RANGES[name]
            if lo == hi:
                p[name] = float(lo)
                continue
            u = rng.random()
            p[name] = float(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
                            if kind == "log" else lo + u * (hi - lo))
    return p


def derived(p: dict[str, float]) -> dict[str, float]:
    """Derived constants: weight, vertical stiffness/damping, resistive coefficient."""
    m_eff = p["mass_mg"] * 1e-6  # mN s^2 / mm
    w = weight_mN(p["mass_mg"])
    k_z = m_eff * (2 * np.pi * p["vertical_mode_hz"]) ** 2
    share_skid = 1.0 - 2.0 * p["claw_load_share"]
    mu_minus = p["mu_skid"] * share_skid + p["mu_claw_forward"] * 2.0 * p["claw_load_share"]
    return {
        "weight_mN": w,
        "vertical_stiffness_mN_per_mm": k_z,
        "vertical_damping_mN_s_per_mm": 2 * p["vertical_damping_ratio"] * np.sqrt(k_z * m_eff),
        "pin_damping_mN_s_per_mm": 2 * p["pin_damping_ratio"]
        * np.sqrt(p["pin_stiffness_mN_per_mm"] * m_eff),
        "mu_minus": mu_minus,
        "resistive_force_mN": mu_minus * w,
    }
