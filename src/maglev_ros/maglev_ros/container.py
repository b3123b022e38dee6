"""The component container: several maglev nodes in one process and one executor thread, as an
rclcpp component container composes nodes (``maglev up --one-process``).

    python -m maglev_ros.container [--activate] --node maglev_sim.plant_node [ROS ARGS...] \
        --node maglev_control.controller_node [ROS ARGS...] ...
    container ...  (the console script, for ``ros2 run`` and the launch file's one_process)

Each ``--node`` names a node module that gives a ``COMPONENT`` (maglev_ros.node_main.Component),
loaded by name as a container loads its components (so this package depends on none of them);
the ROS arguments after it (``--params-file``, ``-p``, ``-r``) are that node's alone. The same
nodes, topics, services and parameters as in three processes; Fast DDS then delivers between
them inside the process, without its transports. ``--activate`` (first): every lifecycle node
is configured and activated once built, before the executor spins (as the launch file does for
the driver of three processes; ``maglev up`` activates it from its client instead).
"""

from __future__ import annotations

import importlib
import sys
from typing import List, Optional, Sequence, Tuple

from maglev_ros import node_main

#: The node modules a container may load (a name outside it is refused, not imported).
KNOWN = ("maglev_sim.plant_node", "maglev_control.controller_node",
         "maglev_driver.driver_node")


def parse(argv: Sequence[str]) -> List[Tuple[str, List[str]]]:
    """[(node module, its ROS arguments)] from ``--node MODULE [ARGS...]`` groups; ValueError
    naming what is wrong."""
    groups: List[Tuple[str, List[str]]] = []
    it = iter(argv)
    for word in it:
        if word == "--node":
            module = next(it, None)
            if module not in KNOWN:
                raise ValueError(f"--node {module!r} is not a maglev node: allowed "
                                 f"{', '.join(KNOWN)}")
            if any(m == module for m, _ in groups):
                raise ValueError(f"--node {module} is given twice")
            groups.append((module, []))
        elif not groups:
            raise ValueError(f"{word!r} before the first --node: each argument belongs to a node")
        elif word != "--ros-args":
            groups[-1][1].append(word)
    if not groups:
        raise ValueError("no --node given: name the node modules to run")
    return groups


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    activate = argv[:1] == ["--activate"]
    try:
        groups = parse(argv[1:] if activate else argv)
    except ValueError as err:
        print(f"maglev container: {err}", file=sys.stderr)
        return 2
    components = [(importlib.import_module(module).COMPONENT, args) for module, args in groups]
    # the process's own arguments are the groups, each node's alone: none is global
    return node_main.run_nodes(components, args=sys.argv[:1], activate=activate)


def run() -> None:
    """The console script: ``main``, then the end of the process without the C exit handlers
    (maglev_ros.node_main.exit_process)."""
    node_main.exit_process(main())


if __name__ == "__main__":
    run()
