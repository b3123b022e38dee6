"""Beyond the paper: the model-based law (``control_law: lqg``) against the paper's I-PD, the
limits they work against, and the margins and robustness of the design (docs/physics.md
s. 6.5-6.7; ``maglev reproduce``'s ``beyond_paper``).

Every experiment runs the offline closed loop (``closed_loop``: the nonlinear plant, the Hall
noise, one sample of delay, the amplifiers at +-2 A), seeded, so each figure repeats exactly.

- ``step_table``: the Fig. 15 step of every axis, both laws measured alike: 2 % settling on the
  true pose from the moment the set-point changes, against the final set-point; overshoot;
  ``precision`` (3 sigma of the raw pose solve: the sensors) and ``precision_true`` (3 sigma of
  the true pose about the set-point) over the last 200 ms of a 0.5 s hold; ``estimate_error``
  (|mean| + 3 sigma of the model-based filter's estimate against the truth, same window);
  ``peak_current_a`` over the step and its hold (not the lift-off: ``maglev reproduce``'s Fig. 15
  table takes it over the whole run); ``saturated_cycles`` (cycles of the step and hold in which
  the allocation's saturation policy limited an axis); ``limit_ms`` (the minimum-time move the
  current limit allows, ``shaping.minimum_time``) and ``floor`` (the estimation floor).
- ``payload``: 10 g placed on the levitated body (a -0.098 N step of force in z): the peak
  deviation and the time from the onset until z stays within +-1 um.
- ``predicted``: each axis's ``precision_true`` as the design predicts it (the closed loop's
  steady-state covariance under the Hall noise, ``loop_analysis.noise_figures``), beside the one
  measured over a 5 s hold.
- ``robustness``: the plant perturbed while the controller keeps its nominal parameters: the
  2^3 corners of the magnets' remanence +-10 %, the body's mass +-25 % (its inertia with it)
  and the Hall sensitivity +-10 %; one extra sample of delay; the amplifiers' bandwidth halved;
  a seeded +-5 % spread of the 14 coils' force constants. Each axis's step in each case, its
  settling judged against the true pose's own final value (a sensitivity error moves where the
  body ends up).
- ``margins``: per axis, the loop broken at the plant input on the sampled model with the
  delay (``loop_analysis.margins``), for both laws; ``sweep_margins`` measures the same by a
  sine injected at the plant input of the nonlinear loop.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from maglev_control import loop_analysis, lqg_design, shaping
from maglev_control.controller import ControllerConfig
from maglev_description.machine import AXIS_NAMES, DEFAULT, G0, Machine
from maglev_driver.amplifier import AmplifierConfig
from maglev_experiments.closed_loop import ClosedLoop, step_and_hold
from maglev_experiments.step_metrics import STEP_SIZES, step_metrics
from maglev_sim.plant import PlantConfig
from maglev_sim.rigid_body import DivergenceError

#: The model-based law's name (``control_law``).
LAW = "lqg"
HOLD_S = 0.5
WINDOW_S = 0.2
PAYLOAD_KG = 0.010
PAYLOAD_BAND_M = 1e-6
#: The robustness cases' seed of the coils' force spread.
SPREAD_SEED = 5


def _law_config(law: str) -> ControllerConfig:
    return ControllerConfig(law=law)


#: um per m, urad per rad: the unit of the precisions, the errors and the floors.
SCALE = 1e6


def step(law: str, axis: str, loop: Optional[ClosedLoop] = None, hold_s: float = HOLD_S,
         **loop_kwargs) -> Dict[str, Any]:
    """One axis's step (module docstring), its figures in um / urad where they are lengths or
    angles; also the records of the step and hold (``t``, ``truth``, ``filtered``)."""
    k = AXIS_NAMES.index(axis)
    size = STEP_SIZES[axis]
    loop = loop or ClosedLoop(controller_config=_law_config(law), **loop_kwargs)
    before, t_step, n0 = step_and_hold(loop, axis, size, hold_s)
    rec = loop.record.arrays()
    m = step_metrics(rec["t"], rec["truth"][:, k], before, before + size, t_step,
                     measured=rec["estimate"][:, k], hold_s=hold_s)
    t = rec["t"][n0:] - t_step
    win = t > hold_s - WINDOW_S
    err = rec["filtered"][n0:, k][win] - rec["truth"][n0:, k][win]
    sc = SCALE
    out = {"step": size, "rise_ms": m["rise_ms"], "settling_ms": m["settling_ms"],
           "overshoot_pct": m["overshoot_pct"], "precision": m["precision"] * sc,
           "precision_true": m["precision_true"] * sc,
           "estimate_error": (abs(float(err.mean())) + 3.0 * float(err.std())) * sc,
           "peak_current_a": float(np.abs(rec["delivered_a"][n0:]).max()),
           "saturated_cycles": int(np.any(rec["limited"][n0:], axis=1).sum())}
    return out


def limits(config: ControllerConfig = ControllerConfig(),
           machine: Machine = DEFAULT) -> Dict[str, float]:
    """Per axis, the minimum time [ms] of its Fig. 15 step that the coils' current limit
    allows on the controller's model, from the hover trim (``shaping.minimum_time``)."""
    models = config.lqg.model.axis_models(machine)
    up, down = shaping.effort_headroom(config.current_limit_a, config.trim_current_a)
    return {a: 1e3 * shaping.minimum_time(models[a], STEP_SIZES[a], float(up[j]),
                                          float(down[j]))
            for j, a in enumerate(AXIS_NAMES)}


def floors(config: ControllerConfig = ControllerConfig(),
           machine: Machine = DEFAULT) -> Dict[str, float]:
    """Per axis, the estimation floor (3 sigma, um / urad; 0 on a stable axis)."""
    d = lqg_design.design(config.lqg, config.period_s, machine)
    return {a: 3.0 * math.sqrt(d.axes[j].floor_variance) * SCALE
            for j, a in enumerate(AXIS_NAMES)}


def step_table(law: str) -> Dict[str, Dict[str, Any]]:
    """``step`` of every axis with ``law``, with ``limit_ms`` and ``floor``."""
    lim, flo = limits(), floors()
    table = {}
    for a in AXIS_NAMES:
        row = step(law, a)
        row["limit_ms"] = lim[a]
        row["floor"] = flo[a]
        table[a] = row
    return table


def payload(law: str, settle_s: float = 0.5, after_s: float = 0.5) -> Dict[str, float]:
    """10 g placed on the levitated body (module docstring): ``peak_deviation_um``,
    ``recovery_ms`` (from the onset to the last exit from the +-1 um band)."""
    loop = ClosedLoop(controller_config=_law_config(law))
    loop.levitate(settle_s=settle_s)
    n0 = len(loop.record.t)
    t0 = loop.time_s
    z0 = float(loop.controller.setpoint[2])
    loop.plant.set_disturbance((0.0, 0.0, -PAYLOAD_KG * G0))
    loop.run(after_s)
    rec = loop.record.arrays()
    dev = rec["truth"][n0:, 2] - z0
    t = rec["t"][n0:] - t0
    out = np.nonzero(np.abs(dev) > PAYLOAD_BAND_M)[0]
    return {"peak_deviation_um": float(np.abs(dev).max() * 1e6),
            "recovery_ms": float(t[out[-1]] * 1e3) if out.size else 0.0}


def predicted(hold_s: float = 5.0, seed: int = 0) -> Dict[str, Dict[str, float]]:
    """Per axis, the design's ``precision_true`` and the one measured over a ``hold_s`` hold
    at the set-point (um / urad)."""
    cfg = _law_config(LAW)
    d = lqg_design.design(cfg.lqg, cfg.period_s)
    loop = ClosedLoop(controller_config=cfg, plant_config=PlantConfig(seed=seed))
    loop.levitate()
    n0 = len(loop.record.t)
    loop.run(hold_s)
    truth = loop.record.arrays()["truth"][n0:]
    out = {}
    for j, a in enumerate(AXIS_NAMES):
        pred = loop_analysis.noise_figures(d, j, lqg_design.HOLD)[0] * SCALE
        meas = 3.0 * float(np.std(truth[:, j] - loop.controller.setpoint[j])) * SCALE
        out[a] = {"precision_true": pred, "measured_precision_true": meas,
                  "measured_over_s": hold_s}
    return out


def perturbed_machine(remanence: float = 1.0, mass: float = 1.0, hall: float = 1.0,
                      machine: Machine = DEFAULT) -> Machine:
    """``machine`` with its magnets' remanence, its body's mass (and inertia) and its Hall
    sensors' sensitivity scaled by these factors."""
    b, m = machine.body, machine
    return dataclasses.replace(
        m, body=dataclasses.replace(b, mass_kg=b.mass_kg * mass, ixx_kgm2=b.ixx_kgm2 * mass,
                                    iyy_kgm2=b.iyy_kgm2 * mass, izz_kgm2=b.izz_kgm2 * mass),
        centering_magnet=dataclasses.replace(
            m.centering_magnet, remanence_t=m.centering_magnet.remanence_t * remanence),
        levitating_magnet=dataclasses.replace(
            m.levitating_magnet, remanence_t=m.levitating_magnet.remanence_t * remanence),
        hall=dataclasses.replace(m.hall, sensitivity_v_per_t=m.hall.sensitivity_v_per_t * hall))


def robustness_cases() -> List[Tuple[str, Dict[str, Any]]]:
    """(name, ClosedLoop keyword arguments) of every robustness case (module docstring)."""
    cases = []
    for rem in (0.9, 1.1):
        for mass in (0.75, 1.25):
            for hall in (0.9, 1.1):
                cases.append((f"remanence x{rem:g}, mass x{mass:g}, Hall sensitivity x{hall:g}",
                              {"plant_machine": perturbed_machine(rem, mass, hall)}))
    cases.append(("one extra sample of delay", {"delay_samples": 2}))
    cases.append(("amplifier bandwidth halved",
                  {"amplifier_config": AmplifierConfig(bandwidth_hz=0.5 * AmplifierConfig()
                                                       .bandwidth_hz)}))
    rng = np.random.default_rng(SPREAD_SEED)
    spread = tuple(float(v) for v in 1.0 + rng.uniform(-0.05, 0.05, 14))
    cases.append((f"coil force constants +-5 % (seed {SPREAD_SEED})",
                  {"plant_config": PlantConfig(force_scale=spread)}))
    return cases


def settling_to_own_final(law: str, axis: str, **loop_kwargs) -> float:
    """The 2 % settling [ms] of ``axis``'s step against the true pose's own final value (the
    mean over the last 100 ms of the hold); inf if it never stays."""
    k = AXIS_NAMES.index(axis)
    size = STEP_SIZES[axis]
    loop = ClosedLoop(controller_config=_law_config(law), **loop_kwargs)
    loop.levitate()
    n0 = len(loop.record.t)
    t0 = loop.time_s
    loop.controller.set_setpoint({axis: size})
    loop.run(HOLD_S)
    rec = loop.record.arrays()
    t = rec["t"][n0:] - t0
    y = rec["truth"][n0:, k]
    final = float(y[t > HOLD_S - 0.1].mean())
    out = np.nonzero(np.abs(y - final) > 0.02 * size)[0]
    if not out.size:
        return 0.0
    if out[-1] + 1 >= t.size:
        return math.inf
    return float(t[out[-1] + 1] * 1e3)


def robustness(law: str = LAW) -> Dict[str, Any]:
    """Every case of ``robustness_cases``: stable (no divergence, a levitation that completes)
    and each axis's settling; the worst case."""
    rows = []
    for name, kwargs in robustness_cases():
        try:
            settle = {a: settling_to_own_final(law, a, **kwargs) for a in AXIS_NAMES}
            stable = all(math.isfinite(v) for v in settle.values())
        except (RuntimeError, DivergenceError) as err:
            settle, stable = {"error": str(err)}, False
        rows.append({"case": name, "stable": stable, "settling_ms": settle})
    worst = max(rows, key=lambda r: max(v for v in r["settling_ms"].values()
                                        if isinstance(v, float)) if r["stable"] else math.inf)
    worst_ms = (max(v for v in worst["settling_ms"].values()) if worst["stable"] else math.inf)
    return {"cases": len(rows), "all_stable": all(r["stable"] for r in rows),
            "worst_settling_ms": worst_ms, "worst_case": worst["case"], "rows": rows}


def model_margins(law: str, config: ControllerConfig = ControllerConfig(),
                  machine: Machine = DEFAULT) -> Dict[str, Dict[str, float]]:
    """Per axis, the margins of ``law``'s loop on the sampled model (for the model-based law
    its hold filter, the one in use while no reference moves and nothing surprises it; the
    move and load filters' beside)."""
    out = {}
    d = lqg_design.design(config.lqg, config.period_s, machine)
    for j, a in enumerate(AXIS_NAMES):
        extra = {}
        if law == LAW:
            p, c = loop_analysis.lqg_loop(d, j, lqg_design.HOLD)
            for w in (lqg_design.MOVE, lqg_design.LOAD):
                mw = loop_analysis.margins(*loop_analysis.lqg_loop(d, j, w), d.dt)
                name = lqg_design.FILTERS[w]
                extra.update({f"{name}_gain_db": mw.gain_db, f"{name}_phase_deg": mw.phase_deg})
        else:
            g = config.gains[j]
            p = loop_analysis.plant(d.axes[j].model, d.dt, d.amp)
            c = loop_analysis.ipd_compensator(g.kp, g.ki, g.kd, g.tau, d.dt)
        m = loop_analysis.margins(p, c, d.dt)
        row = {"gain_db": m.gain_db, "phase_deg": m.phase_deg, "upper_db": m.upper_db,
               "lower_db": m.lower_db, "crossover_rad_s": m.crossover_rad_s}
        row.update(extra)
        out[a] = row
    return out


def sweep_response(law: str, axis: str, omega: float, amplitude: Optional[float] = None,
                   settle_s: float = 0.3, periods: int = 6) -> complex:
    """L(j omega) of ``axis``'s loop measured on the nonlinear loop without noise: an effort
    sine injected at the plant input (at the amplifiers' input, distributed by Eq. 65-71), L
    = -C / U with C the controller's command due and U the plant input's effort (C plus the
    injection), their Fourier coefficients over whole periods after ``settle_s``."""
    k = AXIS_NAMES.index(axis)
    cfg = _law_config(law)
    dt = cfg.period_s
    from maglev_description.matrices import distribution_matrix
    col = distribution_matrix()[:, k]
    amp = 1e-5 if amplitude is None else amplitude  # far below what moves the innovations
    start = {"n": None}

    def inject(idx: np.ndarray) -> np.ndarray:
        if start["n"] is None:
            return np.zeros((idx.size, col.size))
        return (amp * np.sin(omega * (idx - start["n"]) * dt))[:, None] * col[None, :]

    loop = ClosedLoop(controller_config=cfg, plant_config=PlantConfig(noise=False),
                      injection=inject)
    loop.levitate(settle_s=0.3)
    start["n"] = loop.cycles
    n_settle = int(round(settle_s / dt))
    n_per = 2.0 * math.pi / (omega * dt)
    n_meas = int(round(max(periods, math.ceil(0.2 / (n_per * dt))) * n_per))
    n_meas = max(n_meas, 1)
    loop.run((n_settle + n_meas + 1) * dt)
    eff = loop.record.arrays()["efforts_a"][-(n_meas + 1):, k]
    due = eff[:-1]  # the command computed one cycle before acts in this one
    idx = np.arange(n_settle + 1, n_settle + 1 + n_meas)
    d = amp * np.sin(omega * idx * dt)
    u = due + d
    phasor = np.exp(-1j * omega * idx * dt)
    cc = np.sum((due - due.mean()) * phasor)
    uu = np.sum((u - u.mean()) * phasor)
    return complex(-cc / uu)


def sweep_margins(law: str, axis: str, points: int = 5,
                  spread: float = 0.15) -> Dict[str, float]:
    """The margins of ``axis``'s loop from ``sweep_response`` near the crossings the model
    predicts (``points`` frequencies within +-``spread`` of each, interpolated in log
    frequency): the phase margin at |L| = 1 and the gain margins at the crossings of the
    negative real axis. For the model-based law the sweep runs in its hold filter (the
    injection is far too small to move the innovations)."""
    model = model_margins(law)[axis]
    out: Dict[str, float] = {}

    def grid(w0: float) -> np.ndarray:
        return np.geomspace(w0 * (1 - spread), w0 * (1 + spread), points)

    w = grid(model["crossover_rad_s"])
    lw = np.array([sweep_response(law, axis, x) for x in w])
    wc = _crossing(w, np.log(np.abs(lw)))
    lc = complex(np.interp(math.log(wc), np.log(w), lw.real),
                 np.interp(math.log(wc), np.log(w), lw.imag))
    out["phase_deg"] = 180.0 - abs(math.degrees(np.angle(lc)))
    out["crossover_rad_s"] = wc
    for key in ("upper_db", "lower_db"):
        w180 = _phase_crossover(law, axis, key)
        if w180 is None:
            out[key] = math.inf
            continue
        w = grid(w180)
        lw = np.array([sweep_response(law, axis, x) for x in w])
        wx = _crossing(w, lw.imag)
        lx = abs(np.interp(math.log(wx), np.log(w), np.abs(lw)))
        out[key] = -20.0 * math.log10(lx) if key == "upper_db" else 20.0 * math.log10(lx)
    return out


def _crossing(w: np.ndarray, f: np.ndarray) -> float:
    """The frequency where f (sampled at w) changes sign, by linear interpolation in log w."""
    for i in range(len(w) - 1):
        if f[i] == 0.0:
            return float(w[i])
        if f[i] * f[i + 1] < 0:
            lw0, lw1 = math.log(w[i]), math.log(w[i + 1])
            return float(math.exp(lw0 + (lw1 - lw0) * f[i] / (f[i] - f[i + 1])))
    raise ValueError("no crossing within the sweep: widen it")


def _phase_crossover(law: str, axis: str, key: str) -> Optional[float]:
    """The model's frequency [rad/s] of the negative-real-axis crossing that sets the margin
    ``key`` (upper_db: |L| < 1 there; lower_db: |L| > 1), or None."""
    cfg = _law_config(law)
    d = lqg_design.design(cfg.lqg, cfg.period_s)
    j = AXIS_NAMES.index(axis)
    if law == LAW:
        p, c = loop_analysis.lqg_loop(d, j, lqg_design.HOLD)
    else:
        g = cfg.gains[j]
        p = loop_analysis.plant(d.axes[j].model, d.dt, d.amp)
        c = loop_analysis.ipd_compensator(g.kp, g.ki, g.kd, g.tau, d.dt)
    w = np.geomspace(0.5, math.pi / d.dt * 0.999, 4000)
    lw = loop_analysis.loop_response(p, c, w, d.dt)
    best = None
    for i in range(len(w) - 1):
        if lw[i].imag * lw[i + 1].imag < 0 and lw[i].real < 0:
            m = abs(lw[i])
            if (key == "upper_db") == (m < 1.0):
                cand = (abs(math.log(m)), float(w[i]))
                best = cand if best is None or cand < best else best
    return None if best is None else best[1]


def collect() -> Dict[str, Any]:
    """``beyond_paper`` of ``maglev reproduce --json`` (docs/interface.md)."""
    pred = predicted()
    return {
        "law": LAW,
        "step_response": step_table(LAW),
        "ipd_step_response": step_table("ipd"),
        "payload": {"law": payload(LAW), "ipd": payload("ipd")},
        "predicted": pred,
        "robustness": robustness(LAW),
        "margins": {"law": model_margins(LAW), "ipd": model_margins("ipd")},
    }


def format_table(doc: Dict[str, Any]) -> str:
    """The human-readable part of ``maglev reproduce``: both laws beside the paper and the
    limit."""
    lines = ["", "Beyond the paper: the model-based law (lqg) beside the paper's I-PD (offline, "
             "1 kHz, Hall noise, +-2 A; paper: ~100 ms, +-1 um)",
             f"  {'axis':6s}{'step':>8s}  {'settle lqg/ipd':>15s}{'limit':>7s}"
             f"{'overshoot':>11s}{'true precision':>16s}{'predicted':>10s}{'floor':>7s}"
             f"{'est err':>8s}{'peak':>6s}{'sat':>4s}"]
    law, ipd, pred = doc["step_response"], doc["ipd_step_response"], doc["predicted"]
    for a in AXIS_NAMES:
        r, q = law[a], ipd[a]
        unit = "um" if a in ("x", "y", "z") else "urad"
        lines.append(
            f"  {a:6s}{r['step'] * 1e6:5.0f}{unit:>4s}{r['settling_ms']:7.0f}/{q['settling_ms']:3.0f}"
            f" ms{r['limit_ms']:5.1f}ms{r['overshoot_pct']:6.2f}/{q['overshoot_pct']:4.2f}%"
            f"{r['precision_true']:7.2f}/{q['precision_true']:5.2f}{unit:>4s}"
            f"{pred[a]['precision_true']:8.2f}{r['floor']:7.2f}{r['estimate_error']:8.2f}"
            f"{r['peak_current_a']:5.2f}A{r['saturated_cycles']:4d}")
    pl = doc["payload"]
    lines += ["", f"  payload 10 g on z: lqg {pl['law']['peak_deviation_um']:.1f} um peak, back "
              f"within +-1 um after {pl['law']['recovery_ms']:.0f} ms; ipd "
              f"{pl['ipd']['peak_deviation_um']:.1f} um, {pl['ipd']['recovery_ms']:.0f} ms"]
    rb = doc["robustness"]
    lines.append(f"  robustness: {rb['cases']} perturbed plants, "
                 f"{'all stable' if rb['all_stable'] else 'NOT ALL STABLE'}, worst settling "
                 f"{rb['worst_settling_ms']:.0f} ms ({rb['worst_case']})")
    lines.append(f"  margins (model, loop broken at the plant input): {'axis':6s}"
                 f"{'lqg PM / GM':>16s}{'ipd PM / GM':>16s}")
    for a in AXIS_NAMES:
        m, q = doc["margins"]["law"][a], doc["margins"]["ipd"][a]
        lines.append(f"  {'':50s}{a:6s}{m['phase_deg']:8.1f} / {m['gain_db']:4.1f} dB"
                     f"{q['phase_deg']:6.1f} / {q['gain_db']:4.1f} dB")
    return "\n".join(lines)
