"""The controller's health for /diagnostics, from its core (no rclpy): the level, the message
that names every problem, and the values of the controller's own state. The node adds its
counters, the loop's statistics and the middleware's figures."""

from __future__ import annotations

from typing import Dict, Sequence

from maglev_control import lqg_design
from maglev_control.controller import Controller, Mode
from maglev_control.sensor_check import SensorCheck
from maglev_control.supervision import DRIVER_ACTIVE
from maglev_description.machine import AXIS_NAMES

#: Diagnostic levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = 0, 1, 2

#: Counters whose change since the last report is a warning, and what it says.
WARN_COUNTS = (("rejected.hall_voltages", "hall_voltages messages refused"),
               ("rejected.setpoint", "setpoint messages refused"),
               ("invalid_estimates", "invalid pose estimates"),
               ("saturated_cycles", "saturated cycles"))


def status(c: Controller, check: SensorCheck, delta: Dict[str, int], counts: Dict[str, int], *,
           driver_state: str, coil_faults: Sequence[str], last_problem: str,
           compute_mean_s: float):
    """(level, message, values) of the controller ``c`` with its sensor check ``check``:
    ``delta`` the change of the node's counters since the last report (``counts`` its totals:
    ``innovation_warnings`` is counted here), the driver's lifecycle state, the coil faults the
    driver reported since the lift-off, the node's last problem (named when a /clock was lost)
    and the mean compute time of a cycle [s]."""
    mode = c.mode
    flying = mode is not Mode.IDLE
    level, problems = OK, []
    faulty = check.faulty
    for bad, texts in ((c.fault, [f"fault: {c.fault}"]),
                       (delta["callback_errors"], [f"{delta['callback_errors']} callback errors"]),
                       (delta.get("clock_lost"), [last_problem]),
                       (faulty.size, [check.describe(int(i)) for i in faulty]),
                       (coil_faults, list(coil_faults))):
        if bad:
            level = ERROR
            problems.extend(texts)
    warn = []
    if flying and driver_state != DRIVER_ACTIVE:
        warn.append(f"driver is {driver_state}")
    if flying and delta["samples_dropped_no_subscriber"]:
        warn.append("samples dropped: no subscriber on the command topic")
    warn.extend(f"{delta[key]} {what}" for key, what in WARN_COUNTS if delta[key])
    if flying and delta["cycles"] == 0:
        warn.append("no control cycles")
    if flying:
        for axis, t in zip(AXIS_NAMES, c.model_based.innovation_high_s.tolist()):
            if t >= c.config.lqg.innovation_warn_s:
                counts["innovation_warnings"] += 1
                warn.append(f"{axis}: the innovations are beyond the bound for "
                            f"{t * 1e3:.0f} ms (the model does not explain the sensors)")
    if compute_mean_s > 0.5 * c.config.period_s:
        warn.append("mean compute time above half the period")
    if warn and level == OK:
        level = WARN
    problems += warn
    names = c.estimator.sensor_names
    values: Dict[str, object] = {
        "mode": mode.value, "fault": c.fault, "driver_state": driver_state,
        "control_law": c.law,
        "filters": " ".join(lqg_design.FILTERS[k] for k in c.model_based.filters_in_use.tolist()),
        "faulty_sensors": " ".join(names[int(i)] for i in faulty),
        "lost_coils": " ".join(c.allocator.lost),
        "substituted_sensors": " ".join(n for n, f in zip(names, c.failed_sensors) if f),
        "setpoint": " ".join(f"{v:.6g}" for v in c.setpoint.tolist())}
    return level, "; ".join(problems) if problems else f"{mode.value}, ok", values
