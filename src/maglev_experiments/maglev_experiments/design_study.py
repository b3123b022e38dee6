"""The paper's design study (section 3.2, Fig. 8-11, Tables 1-2) and its experiments (Fig. 13,
15), as data: ``maglev reproduce``'s ``design_study`` (docs/design-study.md).

Every function is pure (no files, no randomness beyond the seeded closed loop) and returns a
dict of plain numbers and lists, SI inside; the keys name their units (``_mm``, ``_n``,
``_a``, ...). ``design_study_json()`` gathers them; ``maglev_tools.figures.write_figures``
draws each figure from exactly that dict, so a test checks the data and not the pixels.

- ``fig8``: the axial force on the paper's ideal dipole (m_z = 0.0309 A m^2 in the field of the
  corrected Eq. 4, N = 400, i = 1 A, l = 10 mm) at the fixed offset z = 6.1 mm (the printed
  "z = 0.61" read as 0.61 cm, equivalently 0.61 l), against the solenoid's outer and inner
  diameters D and d; beside it the coaxial model with Table 1's magnet (Ø4 x 6 mm) at the same
  offset; the log sensitivities |dlnF/dlnD| / |dlnF/dlnd| at the paper's D = 18, d = 8 mm.
- ``fig9a`` / ``fig10a``: the axial force at 1 A along the axis for several magnet lengths,
  both field models (layered dipole: the paper's; coaxial: the accurate), the peak of each, the
  force at the nominal placement and the force per magnet mass; ``fig9b`` / ``fig10b``: the
  chosen magnet at several currents.
- ``fig11``: the radial force on the levitating magnet at z0 = -15 mm against the radial offset
  for several currents, from the 3-D off-axis computation (``maglev_sim.off_axis``), beside the
  plant's near-axis expansion -(f'/2) r, the offset up to which that expansion holds, and the
  Earnshaw ratio of the 3-D radial to the 3-D axial stiffness.
- ``fig13``: the free oscillation of z, roll and pitch of the nonlinear plant (the experiment of
  ``paper.free_oscillation``, its series kept), both field models.
- ``fig15``: the Fig. 15 steps of the six axes on the offline closed loop, the paper's I-PD and
  the model-based law (``closed_loop.step_and_hold``, ``step_metrics``).
- ``tables``: Tables 1 and 2 checked: the coil resistance from the turns, the wire, the mean
  turn and copper's resistivity at 20 C against the printed 4.7 and 7.5 Ohm, the copper
  temperature or bare-wire diameter at which the print matches; coil and magnet masses; the
  hover power.

Units in the dicts: lengths in mm, forces in N, currents in A, times in ms or s as named,
poses in um / urad (``unit`` says which).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence

import numpy as np

from maglev_control.controller import ControllerConfig
from maglev_description.machine import AXIS_NAMES, DEFAULT, G0, Machine, Magnet, Solenoid
from maglev_experiments import paper
from maglev_experiments.closed_loop import ClosedLoop, step_and_hold
from maglev_experiments.step_metrics import STEP_SIZES, step_metrics
from maglev_sim import magnetics, off_axis

MM = 1e-3

# --- the paper's numbers and the material constants -------------------------------------------

#: Fig. 8 as the text gives it: an ideal dipole m_z = 0.0309 A m^2 (printed "A/m", misprint 11),
#: N = 400, i = 1 A; the offset printed "z = 0.61", read as 0.61 cm = 6.1 mm from the coil
#: centre (= 0.61 l for the l = 10 mm of Table 1, the coil the figure's D and d vary about).
FIG8 = {"moment_am2": 0.0309, "turns": 400, "current_a": 1.0, "offset_m": 6.1e-3,
        "outer_d_m": 0.018, "inner_d_m": 0.008, "length_m": 0.010}
#: Table 1 and 2 as printed (the project's DEFAULT machine holds the same, N = 17 x 26, 12 x 80).
PAPER_RESISTANCE_OHM = {"table1": 4.7, "table2": 7.5}
PAPER_TRIM_CURRENT_A = 0.9
PAPER_FREE_OSCILLATION_HZ = 5.20  # Fig. 13, measured
PAPER_SETTLING_MS = 100.0  # Fig. 15, "about 100 ms"
PAPER_PRECISION_UM = 1.0  # Fig. 15, "+-1 um"
#: Annealed copper at 20 C (IEC 60028): resistivity [Ohm m], temperature coefficient [1/K],
#: density [kg/m^3]; sintered NdFeB density [kg/m^3] (7.4-7.6 g/cm^3 by grade).
RHO_CU_20C = 1.7241e-8
ALPHA_CU = 0.00393
COPPER_DENSITY = 8890.0
NDFEB_DENSITY = 7500.0
#: The relative error up to which the near-axis expansion is said to hold (Fig. 11).
NEAR_AXIS_TOLERANCE = 0.01

CURRENTS_A = (0.5, 1.0, 1.5, 2.0)
FIG9_LENGTHS_MM = (2.0, 4.0, 6.0, 8.0, 10.0)
FIG10_LENGTHS_MM = (4.0, 6.0, 8.0, 10.0, 12.0)
#: The centering magnet's air gap to the coil's end face at the nominal point [m].
CENTERING_GAP_M = 2e-3




def _magnet(diameter_m: float, length_m: float, remanence_t: float = 1.15) -> Magnet:
    return Magnet("study", diameter_m, length_m, remanence_t)


def _solenoid(outer_m: float, inner_m: float, length_m: float, turns: int) -> Solenoid:
    return Solenoid("study", outer_m, inner_m, length_m, turns, 1.0, 1e-4)


def magnet_mass_kg(mag: Magnet, density: float = NDFEB_DENSITY) -> float:
    """Mass of a cylindrical magnet [kg] (``density`` [kg/m^3])."""
    return density * mag.volume_m3


# --- Fig. 8 ------------------------------------------------------------------------------------

def _fig8_dipole(outer_m, inner_m, length_m, offset_m, turns, moment, current):
    sol = _solenoid(outer_m, inner_m, length_m, turns)
    return float(moment * magnetics.eq4_field_gradient_t_per_m(offset_m, sol, current))


def _fig8_coaxial(outer_m, inner_m, length_m, offset_m, turns, mag, current):
    sol = _solenoid(outer_m, inner_m, length_m, turns)
    return float(current * magnetics.coaxial_force_per_amp(offset_m, sol, mag)[0])


def _log_sensitivity(fun, x0: float, h: float = 1e-4) -> float:
    """d ln|F| / d ln x at x0 (central difference in ln x)."""
    return (math.log(abs(fun(x0 * math.exp(h)))) - math.log(abs(fun(x0 * math.exp(-h))))) / (2 * h)


def fig8(points: int = 29) -> Dict[str, Any]:
    """Fig. 8: the axial force [N] on the magnet at the fixed offset against D (d = 8 mm) and
    against d (D = 18 mm), the paper's dipole in the Eq. 4 field and the coaxial model with
    Table 1's magnet, attraction toward the coil centre counted positive; the log
    sensitivities at the paper's point, also with the winding's cross-section held (the paper
    keeps the turns and the wire: l = l0 (D0 - d0) / (D - d)) instead of the length."""
    p = FIG8
    D0, d0, l0, z0 = p["outer_d_m"], p["inner_d_m"], p["length_m"], p["offset_m"]
    N, m, i = p["turns"], p["moment_am2"], p["current_a"]
    mag = DEFAULT.centering_magnet  # Table 1's: the coaxial model needs the magnet's size
    D = np.linspace(0.012, 0.040, points)
    d = np.linspace(0.005, 0.016, points)
    sign = -1.0  # the magnet beyond the coil's +z end: F_z < 0 is the pull toward the centre
    out: Dict[str, Any] = {
        "offset_mm": z0 / MM, "length_mm": l0 / MM, "turns": N, "moment_am2": m,
        "current_a": i, "magnet_d_mm": mag.diameter_m / MM, "magnet_length_mm": mag.length_m / MM,
        "paper_outer_d_mm": D0 / MM, "paper_inner_d_mm": d0 / MM,
        "outer_d_mm": D / MM, "inner_d_mm": d / MM,
        "force_vs_outer_dipole_n": [sign * _fig8_dipole(x, d0, l0, z0, N, m, i) for x in D],
        "force_vs_inner_dipole_n": [sign * _fig8_dipole(D0, x, l0, z0, N, m, i) for x in d],
        "force_vs_outer_coaxial_n": [sign * _fig8_coaxial(x, d0, l0, z0, N, mag, i) for x in D],
        "force_vs_inner_coaxial_n": [sign * _fig8_coaxial(D0, x, l0, z0, N, mag, i) for x in d],
    }
    out["force_at_paper_point_dipole_n"] = sign * _fig8_dipole(D0, d0, l0, z0, N, m, i)
    out["force_at_paper_point_coaxial_n"] = sign * _fig8_coaxial(D0, d0, l0, z0, N, mag, i)
    for name, force in (("dipole", lambda Do, di, l: _fig8_dipole(Do, di, l, z0, N, m, i)),
                        ("coaxial", lambda Do, di, l: _fig8_coaxial(Do, di, l, z0, N, mag, i))):
        eD = _log_sensitivity(lambda x: force(x, d0, l0), D0)
        ed = _log_sensitivity(lambda x: force(D0, x, l0), d0)
        out[f"elasticity_D_{name}"] = eD
        out[f"elasticity_d_{name}"] = ed
        out[f"sensitivity_D_over_d_{name}"] = abs(eD) / abs(ed)
        area = l0 * (D0 - d0)
        eDa = _log_sensitivity(lambda x: force(x, d0, area / (x - d0)), D0)
        eda = _log_sensitivity(lambda x: force(D0, x, area / (D0 - x)), d0)
        out[f"sensitivity_D_over_d_{name}_fixed_winding_area"] = abs(eDa) / abs(eda)
    out["sensitivity_D_over_d"] = out["sensitivity_D_over_d_dipole"]  # the paper's method
    # the same ratio (dipole, l held) along the offset: where the claim holds
    zs = np.arange(0.25, 20.01, 0.25) * MM
    ratio = []
    for z in zs:
        eD = _log_sensitivity(lambda x: _fig8_dipole(x, d0, l0, z, N, m, i), D0)
        ed = _log_sensitivity(lambda x: _fig8_dipole(D0, x, l0, z, N, m, i), d0)
        ratio.append(abs(eD) / abs(ed))
    out["sensitivity_vs_offset"] = {"offset_mm": zs / MM, "ratio": ratio}
    return out


# --- Fig. 9, 10: axial force against the magnet's length and the current ----------------------

def _axial_curves(sol: Solenoid, diameter_m: float, lengths_mm: Sequence[float],
                  span_m: float, step_m: float, nominal_offset) -> Dict[str, Any]:
    """Both models' attraction toward the coil centre [N at 1 A] along the distance |s| of the
    magnet centre from the coil centre, for each magnet length; the peak (the largest over the
    grid, refined by a parabola through its neighbours), the force at the nominal placement
    ``nominal_offset(l_m)`` [m] and the force per magnet mass."""
    dist = np.arange(0.0, span_m + step_m / 2, step_m)
    s = -dist  # the magnet below the coil centre: f(s) > 0 pulls it toward the centre (+z)
    out: Dict[str, Any] = {"l_m_mm": list(lengths_mm), "magnet_d_mm": diameter_m / MM,
                           "distance_mm": dist / MM,
                           "coil": {"outer_d_mm": sol.outer_diameter_m / MM,
                                    "inner_d_mm": sol.inner_diameter_m / MM,
                                    "length_mm": sol.length_m / MM, "turns": sol.turns}}
    masses = []
    for model in magnetics.MODELS:
        curves, peaks, peak_at, nominal, nominal_at = [], [], [], [], []
        for lm in lengths_mm:
            mag = _magnet(diameter_m, lm * MM)
            fun = (magnetics.coaxial_force_per_amp if model == "coaxial"
                   else magnetics.layered_dipole_force_per_amp)
            f = np.asarray(fun(s, sol, mag))
            k = int(np.argmax(f))
            if 0 < k < f.size - 1:
                a, b, c = f[k - 1], f[k], f[k + 1]
                den = a - 2 * b + c
                x = 0.5 * (a - c) / den if den != 0 else 0.0
                peaks.append(b - 0.25 * (a - c) * x)
                peak_at.append((dist[k] + x * step_m) / MM)
            else:
                peaks.append(f[k])
                peak_at.append(dist[k] / MM)
            s_nom = nominal_offset(lm * MM)
            nominal.append(float(abs(fun(np.array([s_nom]), sol, mag)[0])))
            nominal_at.append(abs(s_nom) / MM)
            curves.append(f)
            if model == "coaxial":
                masses.append(magnet_mass_kg(mag))
        key = "" if model == "coaxial" else "_layered"
        out[f"force_n{key}"] = curves
        out[f"peak_force_n{key}"] = peaks
        out[f"peak_at_mm{key}"] = peak_at
        out[f"nominal_force_n{key}"] = nominal
        out[f"force_per_mass_n_per_kg{key}"] = [f / mm for f, mm in zip(peaks, masses)]
        out[f"nominal_force_per_mass_n_per_kg{key}"] = [f / mm for f, mm in
                                                        zip(nominal, masses)]
    out["nominal_distance_mm"] = nominal_at
    out["magnet_mass_g"] = [mm * 1e3 for mm in masses]
    lm = np.asarray(lengths_mm)
    # d ln F / d ln l_m between neighbouring lengths: 1 = force in proportion to the mass
    out["elasticity"] = (np.diff(np.log(out["peak_force_n"])) / np.diff(np.log(lm))).tolist()
    out["elasticity_at_mm"] = np.sqrt(lm[1:] * lm[:-1]).tolist()
    return out


#: The elasticity d ln F / d ln l_m at which the marginal force per added magnet mass, dF/dm,
#: has fallen to half the average F/m: a knee, not an optimum (F/m itself only falls).
KNEE_ELASTICITY = 0.5


def efficiency(sol: Solenoid, diameter_m: float, lengths_mm: Sequence[float],
               nominal_offset) -> Dict[str, Any]:
    """The force-per-magnet-mass curve at the nominal placement (coaxial model, 1 A): the force
    [N], the magnet's mass [g], F/m [N/kg], the elasticity d ln F / d ln l_m (1: the force grows
    in proportion to the mass), the length [mm] at which it falls to ``KNEE_ELASTICITY`` and
    the length of the largest F/m (the grid's first if F/m only falls)."""
    lm = np.asarray(lengths_mm, dtype=float)
    force = np.array([abs(magnetics.coaxial_force_per_amp(
        np.array([nominal_offset(x * MM)]), sol, _magnet(diameter_m, x * MM))[0]) for x in lm])
    mass = np.array([magnet_mass_kg(_magnet(diameter_m, x * MM)) for x in lm])
    el = np.gradient(np.log(force), np.log(lm))
    below = np.nonzero(el < KNEE_ELASTICITY)[0]
    knee = math.nan
    if below.size and below[0] > 0:
        k = int(below[0])  # el[k - 1] >= knee > el[k]
        knee = float(np.interp(KNEE_ELASTICITY, [el[k], el[k - 1]], [lm[k], lm[k - 1]]))
    fpm = force / mass
    return {"l_m_mm": lm, "force_n": force, "magnet_mass_g": mass * 1e3,
            "force_per_mass_n_per_kg": fpm, "elasticity": el, "knee_elasticity": KNEE_ELASTICITY,
            "knee_l_m_mm": knee, "best_force_per_mass_l_m_mm": float(lm[int(np.argmax(fpm))]),
            "force_per_mass_monotone_falling": bool(np.all(np.diff(fpm) < 0))}


def fig9a(machine: Machine = DEFAULT) -> Dict[str, Any]:
    """Fig. 9(a): centering magnet Ø4 mm, l_m = 2 ... 10 mm, Table 1's coil (18/8/10 mm,
    N = 442) at 1 A; the nominal placement keeps the 2 mm air gap to the coil's end face."""
    sol = machine.centering_solenoid

    def nominal(lm):
        return -(sol.length_m / 2 + CENTERING_GAP_M + lm / 2)
    out = _axial_curves(sol, machine.centering_magnet.diameter_m, FIG9_LENGTHS_MM, 0.030, 2.5e-4,
                        nominal)
    out["chosen_l_m_mm"] = machine.centering_magnet.length_m / MM
    out["z0_mm"] = 10.0
    out["efficiency"] = efficiency(sol, machine.centering_magnet.diameter_m,
                                   np.arange(1.0, 14.01, 0.5), nominal)
    return out


def fig10a(machine: Machine = DEFAULT) -> Dict[str, Any]:
    """Fig. 10(a): levitating magnet Ø10 mm, l_m = 4 ... 12 mm, Table 2's coil (30/16/40 mm,
    the project's N = 960) at 1 A; the nominal placement keeps the magnet's lower face level
    with the coil's lower end (z0 = -15 mm for l_m = 10 mm); also the hover current and power
    of the four levitating coils as the magnets' mass changes the body's."""
    sol = machine.levitating_solenoid

    def nominal(lm):
        return -(sol.length_m / 2 - lm / 2)
    out = _axial_curves(sol, machine.levitating_magnet.diameter_m, FIG10_LENGTHS_MM, 0.045,
                        2.5e-4, nominal)
    out["chosen_l_m_mm"] = machine.levitating_magnet.length_m / MM
    out["z0_mm"] = -15.0
    base = machine.body.mass_kg - 4 * magnet_mass_kg(machine.levitating_magnet)
    body = [base + 4 * g * 1e-3 for g in out["magnet_mass_g"]]
    hover = [mk * G0 / (4 * f) for mk, f in zip(body, out["nominal_force_n"])]
    out["body_mass_kg"] = body
    out["hover_current_a"] = hover
    out["hover_power_w"] = [4 * i * i * sol.resistance_ohm for i in hover]
    eff = efficiency(sol, machine.levitating_magnet.diameter_m, np.arange(1.0, 30.01, 0.5),
                     nominal)
    body = base + 4 * eff["magnet_mass_g"] * 1e-3
    eff["hover_current_a"] = body * G0 / (4 * eff["force_n"])
    k = int(np.argmin(eff["hover_current_a"]))
    eff["least_hover_current_l_m_mm"] = float(eff["l_m_mm"][k])
    eff["least_hover_current_a"] = float(eff["hover_current_a"][k])
    out["efficiency"] = eff
    return out


def _current_curves(sol: Solenoid, mag: Magnet, span_m: float, step_m: float, z0_m: float,
                    currents: Sequence[float] = CURRENTS_A) -> Dict[str, Any]:
    dist = np.arange(0.0, span_m + step_m / 2, step_m)
    f = {m: np.asarray(magnetics.coaxial_force_per_amp(-dist, sol, mag)) if m == "coaxial"
         else np.asarray(magnetics.layered_dipole_force_per_amp(-dist, sol, mag))
         for m in magnetics.MODELS}
    at = {m: float(abs((magnetics.coaxial_force_per_amp if m == "coaxial" else
                        magnetics.layered_dipole_force_per_amp)(np.array([z0_m]), sol, mag)[0]))
          for m in magnetics.MODELS}
    return {"current_a": list(currents), "distance_mm": dist / MM, "z0_mm": z0_m / MM,
            "l_m_mm": mag.length_m / MM, "magnet_d_mm": mag.diameter_m / MM,
            "force_n": [f["coaxial"] * i for i in currents],
            "force_n_layered": [f["layered"] * i for i in currents],
            "force_at_z0_n": [at["coaxial"] * i for i in currents],
            "force_at_z0_n_layered": [at["layered"] * i for i in currents]}


def fig9b(machine: Machine = DEFAULT) -> Dict[str, Any]:
    """Fig. 9(b): the chosen centering magnet (Ø4 x 6 mm) at several currents; the force at
    z0 = 10 mm (the air-core force is the field per ampere times the current)."""
    return _current_curves(machine.centering_solenoid, machine.centering_magnet, 0.030, 5e-4,
                           0.010)


def fig10b(machine: Machine = DEFAULT) -> Dict[str, Any]:
    """Fig. 10(b): the chosen levitating magnet (Ø10 x 10 mm) at several currents; the force at
    z0 = -15 mm."""
    return _current_curves(machine.levitating_solenoid, machine.levitating_magnet, 0.045, 5e-4,
                           -0.015)


# --- Fig. 11: radial force off the axis, in 3-D -----------------------------------------------

def fig11(machine: Machine = DEFAULT, offsets_mm: Sequence[float] = tuple(np.arange(0, 2.51, 0.25)),
          currents: Sequence[float] = CURRENTS_A, z0_m: float = -0.015) -> Dict[str, Any]:
    """Fig. 11: the radial force [N, positive outward] on the levitating magnet at z0 against
    the radial offset, per current, from ``off_axis.magnet_force_per_amp`` (the force is
    linear in the current: the per-ampere force times each current); the plant's near-axis
    expansion -(f'/2) r i beside it (f' from the coaxial force table), its relative error and
    the offset up to which it stays within ``NEAR_AXIS_TOLERANCE`` (linear interpolation of
    the error between the grid points); the 3-D radial and axial stiffnesses on the axis and
    their ratio (Earnshaw: -1/2); the offset at which the magnet touches the bore."""
    sol, mag = machine.levitating_solenoid, machine.levitating_magnet
    r = np.asarray(offsets_mm, dtype=float) * MM
    fr, fz = off_axis.magnet_force_per_amp(sol, mag, z0_m, r)
    slope = float(magnetics.force_table(sol, mag)(z0_m, 1))
    near = -0.5 * slope * r
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.where(r > 0, np.abs(near - fr) / np.abs(fr), 0.0)

    def valid_to(tol: float) -> float:
        over = np.nonzero(err > tol)[0]
        if not over.size:
            return float(r[-1] / MM)
        k = int(over[0])
        return float(np.interp(tol, err[k - 1:k + 1], r[k - 1:k + 1])) / MM
    k_r = off_axis.radial_stiffness_per_amp(sol, mag, z0_m)
    k_z = off_axis.axial_stiffness_per_amp(sol, mag, z0_m)
    return {
        "coil": {"outer_d_mm": sol.outer_diameter_m / MM, "inner_d_mm": sol.inner_diameter_m / MM,
                 "length_mm": sol.length_m / MM, "turns": sol.turns},
        "magnet": {"d_mm": mag.diameter_m / MM, "length_mm": mag.length_m / MM,
                   "remanence_t": mag.remanence_t},
        "z0_mm": z0_m / MM, "offset_mm": r / MM, "current_a": list(currents),
        "radial_force_n": [fr * i for i in currents],
        "axial_force_n": [fz * i for i in currents],
        "radial_force_per_amp_n": fr,
        "near_axis_radial_force_n": [near * i for i in currents],
        "near_axis_relative_error": err,
        "near_axis_tolerance": NEAR_AXIS_TOLERANCE,
        "near_axis_valid_to_mm": valid_to(NEAR_AXIS_TOLERANCE),
        "near_axis_valid_to_mm_5pct": valid_to(0.05),
        "radial_stiffness_per_amp_n_per_m": k_r,
        "axial_stiffness_per_amp_n_per_m": k_z,
        "earnshaw_ratio": k_r / k_z,
        "bore_contact_offset_mm": (sol.inner_diameter_m - mag.diameter_m) / 2 / MM,
    }


# --- Fig. 13: the free oscillation ------------------------------------------------------------

def free_response(axis: str, machine: Machine = DEFAULT, field_model: str = "coaxial",
                  duration_s: float = 0.5, dt_s: float = 2.5e-4) -> Dict[str, Any]:
    """The series behind ``paper.free_oscillation``: the same experiment (the nonlinear plant
    under voltage drive, the trim currents held, 10 um or 0.1 mrad of initial displacement),
    its samples kept; identified by ``paper.identify_second_order``."""
    y, initial = paper.free_response(axis, machine, field_model, duration_s=duration_s,
                                     dt_s=dt_s)
    ident = paper.identify_second_order(y, dt_s)
    return {"t_s": (np.arange(1, y.size + 1) * dt_s), "value": y, "initial": initial,
            "freq_hz": float(ident["freq_hz"]), "damping_ratio": float(ident["damping_ratio"])}


def fig13(machine: Machine = DEFAULT, decimate: int = 4) -> Dict[str, Any]:
    """Fig. 13: z [um] and the tilts [urad] of the free oscillation against time [s], both
    field models, each identified (frequency, damping ratio), the paper's values beside."""
    out: Dict[str, Any] = {"paper_measured_hz": PAPER_FREE_OSCILLATION_HZ,
                           "paper": paper.PAPER_FREE_OSCILLATION, "axes": {}}
    for axis in ("z", "roll", "pitch"):
        row: Dict[str, Any] = {"unit": "um" if axis == "z" else "urad"}
        for model in magnetics.MODELS:
            fr = free_response(axis, machine, model)
            key = "" if model == "coaxial" else "_layered"
            row["t_s"] = fr["t_s"][::decimate]
            row[f"value{key}"] = fr["value"][::decimate] * 1e6
            row[f"freq_hz{key}"] = fr["freq_hz"]
            row[f"damping_ratio{key}"] = fr["damping_ratio"]
        out["axes"][axis] = row
    return out


# --- Fig. 15: the step responses --------------------------------------------------------------

LAWS = ("ipd", "lqg")


def step_series(law: str, axis: str, hold_s: float = 0.5, before_s: float = 0.02
                ) -> Dict[str, Any]:
    """One Fig. 15 step on the offline closed loop (``closed_loop.step_and_hold``: levitate,
    settle, step the set-point by 100 um or 1 mrad, hold), the paper's I-PD (``ipd``) or the
    model-based law (``lqg``): the true pose relative to the set-point before the step [um |
    urad] from ``before_s`` before the step to the end of the hold, the step's figures
    (``step_metrics``)."""
    k = AXIS_NAMES.index(axis)
    size = STEP_SIZES[axis]
    cfg = ControllerConfig(law="lqg") if law == "lqg" else ControllerConfig()
    loop = ClosedLoop(controller_config=cfg)
    before, t_step, _ = step_and_hold(loop, axis, size, hold_s)
    rec = loop.record.arrays()
    m = step_metrics(rec["t"], rec["truth"][:, k], before, before + size, t_step,
                     measured=rec["estimate"][:, k], hold_s=hold_s)
    sel = rec["t"] >= t_step - before_s - 1e-9
    return {"t_ms": (rec["t"][sel] - t_step) * 1e3, "value": (rec["truth"][sel, k] - before) * 1e6,
            "step": size * 1e6, "rise_ms": m["rise_ms"], "settling_ms": m["settling_ms"],
            "overshoot_pct": m["overshoot_pct"], "precision": m["precision"] * 1e6,
            "precision_true": m["precision_true"] * 1e6,
            "peak_current_a": float(np.abs(rec["delivered_a"]).max())}


def fig15(laws: Sequence[str] = LAWS) -> Dict[str, Any]:
    """Fig. 15: every axis's step with each law (``step_series``); units um (x, y, z) and urad
    (roll, pitch, yaw); the paper's ~100 ms and +-1 um."""
    out: Dict[str, Any] = {"paper_settling_ms": PAPER_SETTLING_MS,
                           "paper_precision_um": PAPER_PRECISION_UM, "laws": list(laws),
                           "axes": {}}
    for axis in AXIS_NAMES:
        row: Dict[str, Any] = {"unit": "um" if axis in ("x", "y", "z") else "urad"}
        for law in laws:
            row[law] = step_series(law, axis)
        out["axes"][axis] = row
    return out


# --- Tables 1 and 2 ---------------------------------------------------------------------------

def coil_resistance_ohm(sol: Solenoid, wire_diameter_m: Optional[float] = None,
                        resistivity: float = RHO_CU_20C) -> float:
    """N turns of the mean diameter (D + d) / 2, copper of diameter ``wire_diameter_m``
    (default the table's) [Ohm]."""
    dw = sol.wire_diameter_m if wire_diameter_m is None else wire_diameter_m
    length = sol.turns * math.pi * (sol.outer_diameter_m + sol.inner_diameter_m) / 2
    return resistivity * length / (math.pi * dw * dw / 4)


def coil_table(sol: Solenoid, paper_ohm: float) -> Dict[str, float]:
    """One coil's table check: wire length [m], resistance at 20 C [Ohm] against the print, the
    copper temperature [C] and the bare-wire diameter [mm] at which the print matches, the
    copper mass [g], the fill of the winding window by the wire's square [-]."""
    r20 = coil_resistance_ohm(sol)
    length = sol.turns * math.pi * (sol.outer_diameter_m + sol.inner_diameter_m) / 2
    area = math.pi * sol.wire_diameter_m ** 2 / 4
    window = (sol.outer_diameter_m - sol.inner_diameter_m) / 2 * sol.length_m
    return {"turns": sol.turns, "wire_d_mm": sol.wire_diameter_m / MM,
            "mean_turn_d_mm": (sol.outer_diameter_m + sol.inner_diameter_m) / 2 / MM,
            "wire_length_m": length, "resistance_ohm": r20, "paper_ohm": paper_ohm,
            "ratio_paper_over_computed": paper_ohm / r20,
            "matching_copper_temperature_c": 20.0 + (paper_ohm / r20 - 1.0) / ALPHA_CU,
            "matching_bare_wire_d_mm": sol.wire_diameter_m * math.sqrt(r20 / paper_ohm) / MM,
            "copper_mass_g": COPPER_DENSITY * length * area * 1e3,
            "square_fill": sol.turns * sol.wire_diameter_m ** 2 / window}


def tables(machine: Machine = DEFAULT) -> Dict[str, Any]:
    """Tables 1 and 2 checked (``coil_table``); the magnets' masses; the hover power of the
    four levitating coils at the trim current, with the printed and the computed resistance,
    and at the printed 0.9 A."""
    t1 = coil_table(machine.centering_solenoid, PAPER_RESISTANCE_OHM["table1"])
    t2 = coil_table(machine.levitating_solenoid, PAPER_RESISTANCE_OHM["table2"])
    mc, ml = magnet_mass_kg(machine.centering_magnet), magnet_mass_kg(machine.levitating_magnet)
    t1["magnet_mass_g"], t2["magnet_mass_g"] = mc * 1e3, ml * 1e3
    trim = magnetics.hover_trim_current_a(machine)
    r_print, r_calc = machine.levitating_solenoid.resistance_ohm, t2["resistance_ohm"]
    n_c = sum(1 for c in machine.coils if c.group != "levitating")
    n_l = len(machine.coils) - n_c
    return {
        "table1": t1, "table2": t2,
        "magnets_total_g": (n_c * mc + n_l * ml) * 1e3,
        "magnets_share_of_body": (n_c * mc + n_l * ml) / machine.body.mass_kg,
        "coils_copper_total_g": n_c * t1["copper_mass_g"] + n_l * t2["copper_mass_g"],
        "hover": {"trim_current_a": trim,
                  "power_w": n_l * trim ** 2 * r_print,
                  "power_w_computed_resistance": n_l * trim ** 2 * r_calc,
                  "paper_current_a": PAPER_TRIM_CURRENT_A,
                  "power_w_at_paper_current": n_l * PAPER_TRIM_CURRENT_A ** 2 * r_print},
        "constants": {"resistivity_ohm_m": RHO_CU_20C, "alpha_per_k": ALPHA_CU,
                      "copper_density_kg_m3": COPPER_DENSITY,
                      "ndfeb_density_kg_m3": NDFEB_DENSITY},
    }


# --- everything -------------------------------------------------------------------------------

def design_study(machine: Machine = DEFAULT, experiments: bool = True) -> Dict[str, Any]:
    """Every figure's data (numpy inside); ``experiments``: with Fig. 13 and 15 (the plant and
    the closed loop, about 5 s of the total)."""
    doc: Dict[str, Any] = {"fig8": fig8(), "fig9a": fig9a(machine), "fig9b": fig9b(machine),
                           "fig10a": fig10a(machine), "fig10b": fig10b(machine),
                           "fig11": fig11(machine)}
    t = tables(machine)
    doc["table1"], doc["table2"] = t.pop("table1"), t.pop("table2")
    doc["tables"] = t
    if experiments:
        doc["fig13"] = fig13(machine)
        doc["fig15"] = fig15()
    return doc


def design_study_json(machine: Machine = DEFAULT, experiments: bool = True) -> Dict[str, Any]:
    """``maglev reproduce --json``'s ``design_study``: ``design_study`` as plain JSON numbers,
    8 significant digits (the Fig. 13 and 15 series: um / urad and s / ms to 1e-6 / 1e-4)."""
    doc = design_study(machine, experiments)
    out = paper.plain({k: v for k, v in doc.items() if k not in ("fig13", "fig15")}, significant=8)
    for k in ("fig13", "fig15"):
        if k in doc:
            out[k] = paper.plain(doc[k], digits=6 if k == "fig13" else 4)
    return out


def format_table(ds: Dict[str, Any]) -> str:
    """The design study's findings as text (``maglev reproduce``): Fig. 8's sensitivity, the
    magnet length study, the radial force, Tables 1 and 2 against the print (``ds``:
    ``design_study_json``)."""
    f8, t1, t2, f11 = ds["fig8"], ds["table1"], ds["table2"], ds["fig11"]
    lines = ["", "Design study (Section 3, Fig. 8-11, Tables 1-2; docs/design-study.md)",
             f"  Fig. 8   |dlnF/dlnD| / |dlnF/dlnd| at D = {f8['paper_outer_d_mm']:g}, "
             f"d = {f8['paper_inner_d_mm']:g} mm: {f8['sensitivity_D_over_d']:.2f} (dipole), "
             f"{f8['sensitivity_D_over_d_coaxial']:.2f} (coaxial): D is the more sensitive"]
    for key, name in (("fig9a", "Fig. 9a"), ("fig10a", "Fig. 10a")):
        f = ds[key]
        eff = f["efficiency"]
        lines.append(
            f"  {name:8s} peak force {', '.join(f'{v:.3f}' for v in f['peak_force_n'])} N for "
            f"l_m = {', '.join(f'{v:g}' for v in f['l_m_mm'])} mm; force per magnet mass "
            f"{'falls' if eff['force_per_mass_monotone_falling'] else 'does not fall'} with l_m "
            f"(paper's choice {f['chosen_l_m_mm']:g} mm; half-efficiency knee "
            f"{eff['knee_l_m_mm']:.1f} mm)")
    lines.append(f"  Fig. 11  radial stiffness {f11['radial_stiffness_per_amp_n_per_m']:.2f} "
                 f"N/(m A), axial {f11['axial_stiffness_per_amp_n_per_m']:.2f}: ratio "
                 f"{f11['earnshaw_ratio']:.3f} (Earnshaw -1/2); the near-axis formula holds "
                 f"within 1 % to {f11['near_axis_valid_to_mm']:.2f} mm of radial offset")
    lines.append("  table      turns  wire mm  computed ohm  printed ohm  print at  or bare wire")
    for name, t in (("Table 1", t1), ("Table 2", t2)):
        lines.append(f"  {name:9s} {t['turns']:6d}  {t['wire_d_mm']:7.2f}  "
                     f"{t['resistance_ohm']:12.2f}  {t['paper_ohm']:11.1f}  "
                     f"{t['matching_copper_temperature_c']:5.0f} C  "
                     f"{t['matching_bare_wire_d_mm']:8.3f} mm")
    hover = ds["tables"]["hover"]
    lines.append(f"  hover: {hover['trim_current_a']:.3f} A per levitating coil, "
                 f"{hover['power_w']:.1f} W with the printed resistance "
                 f"({hover['power_w_computed_resistance']:.1f} W computed)")
    return "\n".join(lines)
