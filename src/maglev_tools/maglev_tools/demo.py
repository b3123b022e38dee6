"""``maglev demo``: the main job, the scenario shipped with the project
(maglev_bringup/scenarios/demo.yaml: levitate, a step of every axis and back, land, the Fig. 15
targets as the verdict), played on a new stack (real time, or lockstep) by
maglev_tools.scenario_run. The bag goes to ``bags/demo_<time>/`` with the step table
(``scenario.json``) and a Fig. 15-style PNG."""

from __future__ import annotations

import datetime
from typing import Callable, Optional

from maglev_bringup.environment import scenario_path
from maglev_ros import contract
from maglev_tools import scenario, scenario_run

#: The shipped scenario of ``maglev demo``.
DEMO = "demo.yaml"


def bag_name(now: Optional[datetime.datetime] = None) -> str:
    """``demo_YYYY_MM_DD-HH_MM_SS`` (local time)."""
    return (now or datetime.datetime.now()).strftime("demo_%Y_%m_%d-%H_%M_%S")


def run(out_dir="bags", lockstep: bool = False, namespace: str = contract.NAMESPACE,
        log_dir=None, name: Optional[str] = None,
        write: Callable[[str], None] = lambda s: print(s, flush=True),
        law: Optional[str] = None) -> scenario_run.Report:
    """The demo scenario on a new stack, the controller in ``law`` (None: the scenario's,
    ipd) and the verdict that law's (the scenario's ``expect_for``); scenario_run.RunError if
    it could not complete."""
    s = scenario.load(scenario_path(DEMO))
    if law is not None:
        s = s.with_law(law)
    return scenario_run.run(s, out_dir, lockstep=lockstep, namespace=namespace,
                            name=name or bag_name(), log_dir=log_dir, write=write)
