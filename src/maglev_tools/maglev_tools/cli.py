"""The ``maglev`` command: everyday ROS verbs for the stack without a ROS install (the wheels
ship no ros2cli, rosbag2 or launch). Each verb is thin and calls a module of maglev_tools."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import time

from maglev_tools import reach


class CliError(Exception):
    """An error shown to the user as one line, with exit code ``code`` (default 1)."""

    def __init__(self, text: str, code: int = 1) -> None:
        super().__init__(text)
        self.code = code


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from maglev_experiments import beyond_paper, design_study, paper

    doc = paper.collect()
    doc["design_study"] = design_study.design_study_json()
    if args.figures is not None:
        from maglev_tools import figures
        written = figures.write_figures(args.figures, doc["design_study"])
        print(f"figures: {len(written)} PNGs in {args.figures}", file=sys.stderr)
    if args.report is not None:
        from maglev_tools import report
        print(f"report: {report.write_report(args.report, doc)}", file=sys.stderr)
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(paper.format_table(doc))
        print(beyond_paper.format_table(doc["beyond_paper"]))
        print(design_study.format_table(doc["design_study"]))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from maglev_ros import lifeline
    from maglev_tools import process

    try:
        cmd = process.node_command(args.package, args.executable)
    except LookupError as err:
        raise CliError(str(err)) from None
    # the node replaces this process, as `ros2 run` does; it ends with the process that
    # started this command (maglev_ros.lifeline)
    env = {**process.ros_environment(), **lifeline.environment(os.getppid())}
    os.execve(cmd[0], cmd + args.rest, env)
    return 0  # not reached


def _node_set(text: str):
    """argparse type of ``up --nodes``: names of the stack's nodes, comma-separated, in start
    order (the error names the unknown one and those allowed)."""
    from maglev_tools import process

    known = [n for _, n in process.NODES]
    words = [w.strip() for w in text.split(",") if w.strip()]
    bad = [w for w in words if w not in known]
    if bad or not words:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed one or more of "
                                         f"{', '.join(known)}, separated by commas")
    return tuple(n for n in known if n in words)


#: The topic each node publishes once it is built (``up`` waits for it)
_BUILT = {"plant": "HALL_VOLTAGES", "controller": "COIL_COMMAND", "driver": "COIL_CURRENTS"}


def _cmd_up(args: argparse.Namespace) -> int:
    import json

    from maglev_tools import process
    from maglev_ros import contract

    nodes = args.nodes or tuple(n for _, n in process.NODES)
    split = len(nodes) < len(process.NODES)
    subnet = reach.over_network()  # asked for (the profile's range is SYSTEM_DEFAULT)
    try:
        reach.check_stack_domain(split)
    except reach.ReachError as err:
        raise CliError(str(err), 2) from None
    if args.lockstep and (split or subnet):
        raise CliError("lockstep runs on one host: the plant's clock paces the whole stack, "
                       "node by node; a split or subnet stack runs in real time (leave out "
                       "--lockstep)", 2)
    domain = process.fresh_domain_id()
    env = process.apply_ros_environment(domain)
    stack = process.Stack(domain_id=domain, lockstep=args.lockstep, namespace=args.namespace,
                          log_dir=args.log_dir, one_process=args.one_process)
    ns = stack.namespace or "/maglev"
    state = process.state_file()
    # Ctrl-C, SIGTERM and SIGHUP stop the stack, also while it is starting
    _stop_on_signals()
    import rclpy
    client = None
    try:
        stack.start(nodes)
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        client = process.Client(namespace=ns)
        print(f"maglev up: {', '.join(nodes)} in {ns} "
              f"({'lockstep' if args.lockstep else 'real time'}"
              f"{', one process' if args.one_process else ''}), ROS_DOMAIN_ID={domain}, "
              f"{_discovery_text(subnet, env)}", flush=True)
        activate = args.activate and "driver" in nodes
        if activate:
            client.activate_driver()
        if not client.wait_for_nodes(nodes, timeout_s=60.0):
            raise CliError("the nodes did not all join the graph within 60 s (see --log-dir)")
        if not client.wait_for_publishers([getattr(contract, _BUILT[n]) for n in nodes],
                                          timeout_s=60.0):  # built, not just named
            raise CliError("the nodes did not all start publishing within 60 s (see --log-dir)")
        state.parent.mkdir(parents=True, exist_ok=True)
        state.write_text(json.dumps({"pid": os.getpid(), "domain_id": domain, "namespace": ns,
                                     "nodes": list(nodes)}))
        print(f"{'driver active' if activate else 'up'}. In another shell: "
              f"{_next_step(nodes, activate, ns, domain, split, subnet)}   (Ctrl-C stops the "
              "stack)",
              flush=True)
        while True:  # until Ctrl-C, SIGTERM or SIGHUP (KeyboardInterrupt)
            dead = [n for n, ok in stack.alive().items() if not ok]
            if dead:
                raise CliError(f"node(s) {', '.join(dead)} exited; stopping the stack")
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    except (TimeoutError, RuntimeError, LookupError) as err:
        raise CliError(str(err)) from None
    finally:
        _ignore_stop_signals()  # a second Ctrl-C or SIGTERM must not orphan the nodes
        if client is not None:
            client.close()
        rclpy.try_shutdown()
        codes = stack.stop()
        try:
            if process.running_stack() and process.running_stack()["pid"] == os.getpid():
                state.unlink()
        except OSError:
            pass
        print("maglev up: stopped (" + ", ".join(f"{n} {c}" for n, c in codes.items()) + ")",
              flush=True)
    return 0


def _discovery_text(subnet: bool, env) -> str:
    """How the stack's processes discover each other, said in ``up``'s first line."""
    if not subnet:
        return "localhost only"
    peers = os.environ.get("ROS_STATIC_PEERS", "").strip()
    profile = env.get("FASTRTPS_DEFAULT_PROFILES_FILE")
    return (f"subnet discovery ({'static peers ' + peers.replace(';', ', ') if peers else 'multicast'}"
            f"{', profile ' + profile if profile else ''})")


def _next_step(nodes, activated: bool, ns: str, domain: int, split: bool, subnet: bool) -> str:
    """What to do next, said once the stack is up."""
    where = f" --domain-id {domain}" + (" --discovery subnet" if subnet else "")
    if "driver" in nodes and not activated:
        return f"maglev lifecycle set driver activate{where}"
    if "controller" in nodes:
        return (f"maglev service call {ns}/controller/levitate std_srvs/srv/Trigger '{{}}'"
                f"{where if split else ''}")
    return f"start the controller (maglev up --nodes controller{where})"


def _stop_on_signals() -> None:
    """Ctrl-C (SIGINT), SIGTERM and SIGHUP raise KeyboardInterrupt, so a long-running verb stops
    cleanly. SIGINT too: a command started with ``&`` from a script inherits it ignored, and
    Python then never installs its own handler."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.default_int_handler)


def _ignore_stop_signals() -> None:
    """From here on, cleanup runs to the end: SIGINT, SIGTERM and SIGHUP are ignored (the node
    processes are stopped with SIGINT, then SIGKILL after a timeout)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)


def _check_recorded_stack() -> None:
    """CliError if the stack ``maglev up`` recorded is gone (its ``maglev up`` was killed):
    said at once instead of waiting for nodes that will not answer. The record is removed,
    so the next verb looks for a stack afresh."""
    from maglev_tools import process

    gone = process.gone_stack()
    if gone:
        raise CliError(gone)


@contextlib.contextmanager
def _client(namespace):
    """An rclpy client node in the stack's domain (the user's, or a running `maglev up`'s), shut
    down afterwards; a TimeoutError (no such node or service) becomes a CliError."""
    from maglev_tools import process

    if namespace is None:
        _check_recorded_stack()
    process.apply_ros_environment()
    info = process.running_stack()
    ns = namespace or (info["namespace"] if info else "/maglev")
    import rclpy
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)  # ours stop it
    client = process.Client(namespace=ns)
    try:
        yield client
    except TimeoutError as err:
        raise CliError(f"{err} (is the stack running? `maglev up`)") from None
    finally:
        client.close()
        rclpy.try_shutdown()


def _set_parameter(namespace, node: str, name: str, value) -> str:
    with _client(namespace) as client:
        ((ok, reason),) = client.set_parameters(node, {name: value})
    if not ok:
        raise CliError(f"refused by {client.name(node)}: {reason}")
    return f"{client.name(node)}: {name} = {value!r}"


def _cmd_step(args: argparse.Namespace) -> int:
    from maglev_tools import units

    try:
        value = units.parse(args.value, units.kind_of(args.axis))
    except ValueError as err:
        raise CliError(str(err)) from None
    print(_set_parameter(args.namespace, "controller", f"setpoint.{args.axis}", value))
    return 0


def _list_parameters(namespace, node) -> int:
    """``param list [NODE]``: the parameter names of NODE, or of every node of the stack."""
    with _client(namespace) as client:
        for name in [node] if node else ["plant", "controller", "driver"]:
            names = client.list_parameters(name)
            if node is None:  # as ros2 param list: a heading per node, names indented
                print(f"{client.name(name)}:")
            for n in names:
                print(n if node else f"  {n}", flush=True)
    return 0


def _cmd_param(args: argparse.Namespace) -> int:
    import yaml

    if args.verb == "list":
        return _list_parameters(args.namespace, args.node)
    if args.node is None or args.name is None:
        raise CliError(f"param {args.verb} needs NODE NAME" + (" VALUE" if args.verb == "set"
                                                                else ""))
    if args.verb == "set":
        if args.value is None:
            raise CliError("param set needs NODE NAME VALUE")
        try:
            value = yaml.safe_load(args.value)
        except yaml.YAMLError as err:
            raise CliError(f"bad YAML {args.value!r}: {str(err).splitlines()[0]}") from None
        allowed = (bool, int, float, str)
        if not (isinstance(value, allowed) or (
                isinstance(value, list) and value and len({type(v) for v in value}) == 1
                and isinstance(value[0], allowed))):
            raise CliError(f"{args.value!r} is not a parameter value: allowed a bool, an "
                           "integer, a float, a string or a list of one of them")
        print(_set_parameter(args.namespace, args.node, args.name, value))
        return 0
    with _client(args.namespace) as client:
        got = client.get_parameters(args.node, [args.name])
    if got[args.name] is None:
        raise CliError(f"{args.node} has no parameter {args.name!r}")
    print(got[args.name])
    return 0


def _with_graph(namespace, body):
    """Run ``body(graph, ns)`` with an introspect.Graph on a client node; errors as CliError."""
    from maglev_tools import introspect

    with _client(namespace) as client:
        try:
            return body(introspect.Graph(client), client.namespace)
        except introspect.GraphError as err:
            raise CliError(str(err)) from None


def _print_names(pairs, show_types: bool) -> None:
    for name, types in pairs:
        print(f"{name} [{', '.join(types)}]" if show_types else name, flush=True)


def _cmd_topic(args: argparse.Namespace) -> int:
    from maglev_tools import introspect

    def body(g, ns):
        if args.verb == "list":
            g.discover(min_s=args.spin_time)
            _print_names(g.topics(), args.show_types)
            return 0
        if not args.topic:
            raise CliError(f"topic {args.verb} needs a TOPIC")
        if args.window < 2:
            raise CliError(f"--window {args.window} is invalid: allowed an integer >= 2")
        topic = introspect.resolve(args.topic, ns)
        out = lambda line: print(line, flush=True)  # noqa: E731
        if args.verb == "echo":
            count = 1 if args.once else args.count
            n = introspect.echo(g, topic, out, count=count, timeout_s=args.timeout)
            if count is not None and n < count:
                raise CliError(f"{n} of {count} message(s) on {topic} in {args.timeout} s")
            return 0
        introspect.hz(g, topic, out, window=args.window, duration_s=args.duration)
        return 0
    try:
        return _with_graph(args.namespace, body)
    except KeyboardInterrupt:
        return 0


def _cmd_service(args: argparse.Namespace) -> int:
    from maglev_tools import interfaces
    from maglev_tools import introspect

    def body(g, ns):
        if args.verb == "list":
            g.discover(min_s=args.spin_time)
            _print_names(g.services(), args.show_types)
            return 0
        if not args.name or not args.type:
            raise CliError("service call needs NAME TYPE [YAML]")
        service = introspect.resolve(args.name, ns)
        response = g.call(service, args.type, args.request or "", timeout_s=args.timeout)
        print(introspect.format_message(response), flush=True)
        reason = interfaces.refusal(response)
        if reason is not None:
            raise CliError(f"refused by {service}: {reason}")
        return 0
    return _with_graph(args.namespace, body)


def _cmd_bag(args: argparse.Namespace) -> int:
    import pathlib

    from maglev_tools import bag

    from maglev_tools import process

    if args.verb == "info":
        try:
            for path in args.paths:
                print(bag.format_info(bag.info(path), verbose=args.verbose), flush=True)
        except (OSError, ValueError) as err:
            raise CliError(str(err)) from None
        return 0
    if args.verb == "reindex":  # 0 done, 1 refused (nothing to recover, I/O), 2 not a bag
        try:
            result = bag.reindex(args.path)
        except (FileNotFoundError, NotADirectoryError, bag.BagInputError) as err:
            print(f"maglev bag reindex: {err}", file=sys.stderr)
            return 2
        except (bag.ReindexRefused, OSError) as err:
            print(f"maglev bag reindex: {err}", file=sys.stderr)
            return 1
        for line in bag.format_reindex(result).splitlines():
            print(f"maglev bag reindex: {result.path}: {line}", flush=True)
        return 0
    if args.verb == "diff":  # 0 identical, 1 different, 2 an error
        try:
            result = bag.diff(args.a, args.b, tolerance=args.tolerance, topics=args.topic,
                              exclude=args.exclude or ())
        except (OSError, ValueError) as err:
            print(f"maglev bag diff: {err}", file=sys.stderr)
            return 2
        print(result.format(), flush=True)
        return 0 if result.identical else 1
    if not args.paths and not args.all:
        raise CliError("bag record needs TOPIC... or -a")
    if args.paths and args.all:
        raise CliError("bag record takes TOPIC... or -a, not both")
    if args.namespace is None:
        _check_recorded_stack()
    process.apply_ros_environment()
    info = process.running_stack()
    ns = args.namespace or (info["namespace"] if info else "/maglev")
    out = pathlib.Path(args.output) if args.output else bag.default_bag_path()
    tty = sys.stdout.isatty()

    def progress(p):
        line = bag.format_progress(p)
        print("\r" + line if tty else line, end="" if tty else "\n", flush=True)
    print(f"maglev bag record: {out} ({'every topic' if args.all else ', '.join(args.paths)}; "
          "Ctrl-C stops)", flush=True)
    _stop_on_signals()
    try:
        result = bag.record(out, args.paths, all_topics=args.all, duration_s=args.duration,
                            namespace=ns, on_progress=progress)
    except (OSError, ValueError) as err:
        raise CliError(str(err)) from None
    if tty:
        print()
    print(f"maglev bag record: {result.messages} messages on {len(result.counts)} topics in "
          f"{result.wall_s:.1f} s -> {result.path}", flush=True)
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from maglev_tools import plot

    try:
        if not args.rate_hz > 0:
            raise ValueError(f"--rate-hz {args.rate_hz!r} is invalid: allowed (0, inf)")
        out = plot.plot(args.bag, args.output, period_s=1.0 / args.rate_hz, full=args.full)
    except (OSError, ValueError) as err:
        raise CliError(str(err)) from None
    print(f"maglev plot: {out}", flush=True)
    return 0


def _progress(as_json: bool):
    """Where a run's progress lines go: stdout, or stderr when stdout carries the JSON."""
    out = sys.stderr if as_json else sys.stdout
    return lambda text: print(text, file=out, flush=True)


def _finish_scenario(report, as_json: bool) -> int:
    from maglev_tools import scenario_run

    if as_json:
        print(json.dumps(report.as_dict(), indent=2), flush=True)
    else:
        print(scenario_run.format_report(report), flush=True)
    return report.exit_code


def _cmd_demo(args: argparse.Namespace) -> int:
    from maglev_tools import demo, scenario, scenario_run

    _stop_on_signals()
    try:
        report = demo.run(args.output, lockstep=args.lockstep, name=args.name,
                          log_dir=args.log_dir, write=_progress(args.json), law=args.law)
    except scenario.ScenarioError as err:
        raise CliError(str(err), scenario_run.NOT_RUN) from None
    except (scenario_run.RunError, TimeoutError, RuntimeError, ValueError, OSError) as err:
        raise CliError(str(err), scenario_run.NOT_RUN) from None
    return _finish_scenario(report, args.json)


def _scenario_file(text: str):
    """A scenario path, or the name of one shipped with the project (``demo``,
    ``maglev_bringup/scenarios/demo.yaml``)."""
    import pathlib

    from maglev_bringup.environment import scenario_path

    p = pathlib.Path(text)
    if p.is_file():
        return p
    name = p.name if p.suffix in (".yaml", ".yml") else p.name + ".yaml"
    if len(p.parts) == 1 or p.parts[-2:-1] == ("scenarios",):
        try:
            return scenario_path(name)
        except FileNotFoundError:
            pass
    return p  # scenario.load says it cannot be read


def _cmd_scenario(args: argparse.Namespace) -> int:
    from maglev_ros import contract
    from maglev_tools import scenario, scenario_run

    try:
        s = scenario.load(_scenario_file(args.file))
    except scenario.ScenarioError as err:
        raise CliError(f"refused: {err}", scenario_run.NOT_RUN) from None
    if args.law is not None:
        s = s.with_law(args.law)
    if args.action == "check":
        n = len(s.events)
        print(f"{s.path}: scenario {s.name!r}, {n} events, {len(s.bounds())} bounds: well formed",
              flush=True)
        return 0
    namespace = contract.NAMESPACE
    if args.attach:
        from maglev_tools import process

        _check_recorded_stack()
        info = process.running_stack()
        namespace = info["namespace"] if info else namespace
    _stop_on_signals()
    try:
        report = scenario_run.run(s, args.output, lockstep=args.lockstep, name=args.name,
                                  log_dir=args.log_dir, write=_progress(args.json),
                                  namespace=namespace, attach=args.attach)
    except (scenario_run.RunError, TimeoutError, RuntimeError, ValueError, OSError) as err:
        raise CliError(str(err), scenario_run.NOT_RUN) from None
    return _finish_scenario(report, args.json)


def _cmd_faults(args: argparse.Namespace) -> int:
    import tempfile

    from maglev_tools import fault_matrix

    lockstep = not args.realtime
    try:
        rows = fault_matrix.select(fault_matrix.matrix(lockstep), args.only)
    except ValueError as err:
        raise CliError(str(err), 2) from None
    _stop_on_signals()
    tmp = tempfile.TemporaryDirectory(prefix="maglev-faults-") if args.output is None else None
    try:
        result = fault_matrix.run(rows, args.output or tmp.name, lockstep=lockstep,
                            name=args.name, write=_progress(args.json), log_dir=args.log_dir,
                            processes=args.realtime)
    except (TimeoutError, RuntimeError, ValueError, OSError) as err:
        raise CliError(str(err), 2) from None
    finally:
        if tmp is not None:
            tmp.cleanup()
    if tmp is not None:
        result.bag = ""  # removed with the temporary directory
    if args.json:
        print(json.dumps(result.as_dict(), indent=2), flush=True)
    else:
        print(fault_matrix.format_result(result), flush=True)
    return 0 if result.passed else 1


def _cmd_soak(args: argparse.Namespace) -> int:
    from maglev_tools import soak

    _stop_on_signals()
    try:
        report = soak.run(args.minutes, record_dir=args.record, step_s=args.step_s,
                          write=_progress(args.json), log_dir=args.log_dir)
    except (TimeoutError, RuntimeError, ValueError, OSError) as err:
        raise CliError(str(err), 2) from None
    if args.json:
        print(json.dumps(report, indent=2), flush=True)
    else:
        print(soak.format_report(report), flush=True)
    return 0 if not soak.passed(report) else 1


def _bench(argv) -> int:
    """``maglev bench``: the harness in the repository's benchmarks/ (measuring code, not part
    of the installed product)."""
    import pathlib

    import maglev_tools
    script = pathlib.Path(maglev_tools.__file__).resolve().parents[3] / "benchmarks" / "bench.py"
    if not script.is_file():
        print("maglev bench: the benchmarks live in the source repository (benchmarks/bench.py),"
              " which this installation does not have", file=sys.stderr)
        return 1
    os.execv(sys.executable, [sys.executable, str(script), *argv])
    return 0  # not reached


def _run_options(p: argparse.ArgumentParser, default_name: str) -> None:
    """The options of a verb that plays a scenario (``demo``, ``scenario run``)."""
    import pathlib

    p.add_argument("--lockstep", action="store_true",
                   help="simulated time, exact: each event at its plant step (default: real time)")
    p.add_argument("-o", "--output", default="bags", help="directory for the bag (bags/)")
    p.add_argument("--name", default=None, help=f"the bag's name (default {default_name})")
    p.add_argument("--json", action="store_true", help="the report as JSON (progress on stderr)")
    p.add_argument("--log-dir", default=None, type=pathlib.Path,
                   help="write each node's output to DIR/<node>.log (default: discarded)")
    p.add_argument("--law", default=None, choices=("ipd", "lqg"),
                   help="the controller's control_law (default: the scenario's, else ipd); "
                        "the verdict is the scenario's expect_for that law if it has one")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="maglev", description="maglev control stack tools.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    import pathlib

    rep = sub.add_parser("reproduce", help="the paper's numbers recomputed (Table 3, Eq. 53-58, "
                                           "Fig. 8-11, 13, 15, Tables 1-2)")
    rep.add_argument("--json", action="store_true", help="print JSON instead of a table")
    rep.add_argument("--figures", type=pathlib.Path, metavar="DIR", default=None,
                     help="also write the paper's figures, computed, as PNGs into DIR (Fig. 8, "
                          "9a, 9b, 10a, 10b, 11, 13, 15, force per magnet mass, Tables 1-2)")
    rep.add_argument("--report", type=pathlib.Path, metavar="DIR", default=None,
                     help="also write one page, README.md in DIR, with every table and figure "
                          "beside the paper's numbers and the paper's misprints")
    rep.set_defaults(func=_cmd_reproduce)

    from maglev_tools import lifecycle_verbs
    lifecycle_verbs.add_lifecycle_parser(sub)
    lifecycle_verbs.add_node_parser(sub)

    from maglev_tools import view
    vp = sub.add_parser("view", help=view.HELP, description=view.DESCRIPTION)
    view.add_arguments(vp)
    reach.add_arguments(vp)
    vp.set_defaults(func=view.run)

    from maglev_tools import design_verb
    dp = sub.add_parser("design", help=design_verb.HELP)
    design_verb.add_arguments(dp)
    dp.set_defaults(func=design_verb.run)

    run = sub.add_parser("run", help="start one node, like `ros2 run PKG EXE [--ros-args ...]`")
    run.add_argument("package")
    run.add_argument("executable")
    run.add_argument("rest", nargs=argparse.REMAINDER, help="--ros-args ... passed through")
    run.set_defaults(func=_cmd_run)

    up = sub.add_parser("up", help="start plant, controller and driver, activate the driver; "
                                   "Ctrl-C stops them")
    up.add_argument("--lockstep", action="store_true",
                    help="the plant owns /clock and steps once per control cycle")
    up.add_argument("--namespace", default=None, help="namespace of the stack (default /maglev)")
    up.add_argument("--log-dir", default=None, type=lambda s: __import__("pathlib").Path(s),
                    help="write each node's output to DIR/<node>.log (one process: "
                         "DIR/stack.log)")
    up.add_argument("--nodes", type=_node_set, default=None,
                    metavar="NODE[,NODE]",
                    help="start only these of plant, controller, driver (default all three; "
                         "a split stack needs --domain-id, see README: Deployment)")
    up.add_argument("--activate", action=argparse.BooleanOptionalAction, default=True,
                    help="activate the driver once it is up, if it is started here (default "
                         "on; --no-activate: `maglev lifecycle set driver activate` later)")
    up.add_argument("--one-process", action="store_true",
                    help="the three nodes in one process and one executor thread, as a "
                         "component container runs them (default: a process each)")
    reach.add_arguments(up)
    up.set_defaults(func=_cmd_up)

    step = sub.add_parser("step", help="set the set-point of one axis (a step): "
                                       "`maglev step z 100um`, `maglev step yaw 1mrad`")
    step.add_argument("axis", choices=("x", "y", "z", "roll", "pitch", "yaw"))
    step.add_argument("value", help="with a unit: m mm um nm | rad mrad urad deg (bare: SI)")
    step.add_argument("--namespace", default=None,
                      help="namespace of the stack (default: the running `maglev up`'s)")
    reach.add_arguments(step)
    step.set_defaults(func=_cmd_step)

    param = sub.add_parser("param", help="like `ros2 param list [NODE] | get NODE NAME | set NODE "
                                         "NAME VALUE`; NODE is relative to the namespace "
                                         "(controller, plant, driver)")
    param.add_argument("verb", choices=("list", "get", "set"))
    param.add_argument("node", nargs="?")
    param.add_argument("name", nargs="?")
    param.add_argument("value", nargs="?", help="YAML value for set (e.g. 0.0001, true)")
    param.add_argument("--namespace", default=None)
    reach.add_arguments(param)
    param.set_defaults(func=_cmd_param)

    topic = sub.add_parser("topic", help="like `ros2 topic list | echo TOPIC | hz TOPIC` "
                                         "(relative names are in the stack's namespace)")
    topic.add_argument("verb", choices=("list", "echo", "hz"))
    topic.add_argument("topic", nargs="?")
    topic.add_argument("-t", "--show-types", action="store_true", help="list: with types")
    topic.add_argument("--spin-time", type=float, default=2.0,
                       help="list: seconds to discover at least (then until the graph is quiet)")
    topic.add_argument("--once", action="store_true", help="echo: one message, then exit")
    topic.add_argument("-n", "--count", type=int, default=None, help="echo: N messages")
    topic.add_argument("--timeout", type=float, default=None,
                       help="echo: give up after S seconds (exit 1 if short of --once/-n)")
    topic.add_argument("--window", type=int, default=10000, help="hz: messages in the window")
    topic.add_argument("--duration", type=float, default=None, help="hz: stop after S seconds")
    topic.add_argument("--namespace", default=None)
    reach.add_arguments(topic)
    topic.set_defaults(func=_cmd_topic)

    service = sub.add_parser("service", help="like `ros2 service list | call NAME TYPE YAML`")
    service.add_argument("verb", choices=("list", "call"))
    service.add_argument("name", nargs="?")
    service.add_argument("type", nargs="?", help="e.g. std_srvs/srv/Trigger")
    service.add_argument("request", nargs="?", help="the request as YAML, e.g. '{data: true}'")
    service.add_argument("-t", "--show-types", action="store_true", help="list: with types")
    service.add_argument("--spin-time", type=float, default=2.0,
                         help="list: seconds to discover at least (then until the graph is quiet)")
    service.add_argument("--timeout", type=float, default=10.0, help="call: seconds to wait")
    service.add_argument("--namespace", default=None)
    reach.add_arguments(service)
    service.set_defaults(func=_cmd_service)

    bagp = sub.add_parser("bag", help="`bag record [-o DIR] [TOPIC... | -a]`, `bag info PATH`, "
                                      "`bag reindex DIR`, `bag diff A B` (rosbag2 directories: "
                                      "metadata.yaml + MCAP)")
    bagsub = bagp.add_subparsers(dest="verb", metavar="VERB")
    bagsub.required = True
    rec = bagsub.add_parser("record", help="record topics into a new bag; Ctrl-C stops")
    rec.add_argument("paths", nargs="*", metavar="TOPIC",
                     help="topics (relative ones in the stack's namespace)")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic")
    rec.add_argument("-o", "--output", default=None,
                     help="the new bag directory (default bags/rosbag2_<time>)")
    rec.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    rec.add_argument("--namespace", default=None)
    reach.add_arguments(rec)
    rec.set_defaults(func=_cmd_bag)
    inf = bagsub.add_parser("info", help="what a bag holds (like `ros2 bag info`)")
    inf.add_argument("paths", nargs="+", metavar="PATH")
    inf.add_argument("-v", "--verbose", action="store_true", help="with QoS and type hashes")
    inf.set_defaults(func=_cmd_bag)
    rei = bagsub.add_parser(
        "reindex", help="make the bag of a killed recorder valid (like `ros2 bag reindex`)",
        description="Make a bag valid again. An MCAP file without summary and footer (its "
                    "recorder was killed) is rewritten with every complete chunk, its summary "
                    "and footer, and replaces the old one atomically; the unfinished end is "
                    "dropped (at most the last second of the recording). metadata.yaml is "
                    "written anew with the true per-topic counts and time span. Exit 0 done, "
                    "1 refused (nothing to recover), 2 not a bag directory.")
    rei.add_argument("path", metavar="DIR", help="the bag directory")
    rei.set_defaults(func=_cmd_bag)
    dif = bagsub.add_parser(
        "diff", help="compare two bags topic by topic (exit 0 identical, 1 not, 2 an error)",
        description="Compare bags A and B: one line per topic, 'identical (N messages)', "
                    "'counts differ: N vs M', 'message I differs: FIELD: X vs Y' (I counts from "
                    "0 in log-time order), 'types differ' or 'only in A|B'. Identical means the "
                    "same topics and, per topic, the same type, the same number of messages and "
                    "byte-identical messages in order; receive (log) and publish times are not "
                    "compared. /rosout, /diagnostics and /parameter_events differ from run to "
                    "run: leave them out with --exclude, or name the topics with --topic. "
                    "Exit 0 identical, 1 different, 2 an error (no such bag, a bad option).")
    dif.add_argument("a", metavar="A", help="a bag directory (or .mcap file)")
    dif.add_argument("b", metavar="B", help="the bag to compare it with")
    dif.add_argument("--tolerance", type=float, default=None, metavar="X",
                     help="decode the messages (rosbags, each bag's own definitions) and let "
                          "float fields differ by up to X (absolute; NaN equals NaN); "
                          "integers (stamps included), strings, booleans and sequence lengths "
                          "stay exact")
    dif.add_argument("--topic", nargs="+", action="extend", default=None, metavar="T",
                     help="compare only these topics (absolute names; each must be in A or B)")
    dif.add_argument("--exclude", nargs="+", action="extend", default=None, metavar="T",
                     help="leave these topics out, e.g. --exclude /rosout /diagnostics "
                          "/parameter_events")
    dif.set_defaults(func=_cmd_bag)

    plotp = sub.add_parser("plot", help="Fig. 15-style PNG of a bag (reference, estimate, truth "
                                        "and the errors per axis)")
    plotp.add_argument("bag")
    plotp.add_argument("-o", "--output", default=None, help="PNG path (default: in the bag)")
    plotp.add_argument("--rate-hz", type=float, default=1000.0,
                       help="the plant rate of a real-time bag (its time base)")
    plotp.add_argument("--full", action="store_true",
                       help="the whole bag (default: around the set-point steps)")
    plotp.set_defaults(func=_cmd_plot)

    demop = sub.add_parser("demo", help="the main job: the shipped scenario (levitate, step every "
                                        "axis and back, land) on a new stack, recorded, with "
                                        "the metrics, the verdict and a plot")
    _run_options(demop, "demo_<time>")
    demop.set_defaults(func=_cmd_demo)

    scen = sub.add_parser("scenario", help="`scenario run FILE [--lockstep] [-o DIR]`: a timed "
                                           "experiment on plant time (docs/scenarios.md); "
                                           "`scenario check FILE`: refuse or accept the file")
    scensub = scen.add_subparsers(dest="action", required=True)
    srun = scensub.add_parser("run", help="play a scenario on a new stack (or, --attach, the "
                                          "running one), record it, print the metrics and "
                                          "the verdict (exit 0 pass, 1 an expectation "
                                          "failed, 2 refused or not completed)")
    srun.add_argument("file", help="a scenario file, or the name of a shipped one (demo)")
    _run_options(srun, "<scenario>_<time>")
    srun.add_argument("--attach", action="store_true",
                      help="play it on the stack that runs already (`maglev up` here, or the "
                           "domain the options below name, on another host too), in real "
                           "time: its parameters set on the running nodes and put back "
                           "afterwards, the stack left running")
    reach.add_arguments(srun)
    srun.set_defaults(func=_cmd_scenario)
    schk = scensub.add_parser("check", help="check a scenario file without running it")
    schk.add_argument("file")
    schk.add_argument("--law", default=None, choices=("ipd", "lqg"),
                      help="check with the controller in this control_law (its bounds)")
    schk.set_defaults(func=_cmd_scenario)

    fp = sub.add_parser("faults", help="the fault matrix: each injected fault met on one stack, "
                                       "lockstep by default (exact), its reaction judged "
                                       "(exit 0 every row meets its criterion, 1 not, 2 not run;"
                                       " docs/faults.md)")
    fp.add_argument("--realtime", action="store_true",
                    help="on the real-time stack (wall time), with the process faults")
    fp.add_argument("--only", nargs="+", default=(), metavar="PATTERN",
                    help="the rows whose name matches a glob, e.g. 'hall z1 *' 'coil G *'")
    fp.add_argument("--json", action="store_true", help="the rows as JSON (progress on stderr)")
    fp.add_argument("-o", "--output", default=None,
                    help="keep the bag in this directory (default: a temporary one, removed)")
    fp.add_argument("--name", default="faults", help="the bag's name (faults)")
    fp.add_argument("--log-dir", default=None, type=pathlib.Path,
                    help="write each node's output to DIR/<node>.log (default: discarded)")
    fp.set_defaults(func=_cmd_faults)

    sp = sub.add_parser("soak", help="keep the real-time stack levitated for M minutes with a "
                                     "set-point step every few seconds; report on-time share, "
                                     "trips, memory growth (exit 0 goals met, 1 missed, 2 not "
                                     "run)")
    sp.add_argument("--minutes", type=float, default=10.0, help="how long (10)")
    sp.add_argument("--step-s", type=float, default=5.0, help="seconds between steps (5)")
    sp.add_argument("--record", nargs="?", const="bags", default=None, metavar="DIR",
                    help="record every topic into DIR/soak_<time> (bags/)")
    sp.add_argument("--json", action="store_true", help="the report as JSON")
    sp.add_argument("--log-dir", default=None, type=pathlib.Path,
                    help="write each node's output to DIR/<node>.log (default: discarded)")
    sp.set_defaults(func=_cmd_soak)

    benchp = sub.add_parser("bench", add_help=False,
                            help="benchmarks: loop timing against the middleware's own limit, "
                                 "offline simulation speed (writes BENCHMARKS.md); "
                                 "`maglev bench --help` for the options")
    benchp.add_argument("options", nargs="*", help="see `maglev bench --help`")
    return parser


def join_negative_values(argv):
    """``--opt -15mm`` as ``--opt=-15mm``, and a negative quantity among the last positional
    arguments after a ``--`` (``step z -- -50um``): argparse reads a token that starts with "-"
    as an option unless it is a plain number, so a negative quantity with a unit would be
    refused. Nothing after ``--`` or in ``run``'s pass-through arguments changes."""
    if argv[:1] == ["run"]:
        return list(argv)
    out = []
    for k, tok in enumerate(argv):
        if tok == "--":
            return out + list(argv[k:])
        if len(tok) > 1 and tok[0] == "-" and (tok[1].isdigit() or tok[1] == "."):
            if out and out[-1].startswith("--") and "=" not in out[-1]:
                out[-1] = f"{out[-1]}={tok}"  # an option's value
                continue
            if not any(t.startswith("-") and not _negative(t) for t in argv[k + 1:]):
                return out + ["--"] + list(argv[k:])  # positionals only from here on
        out.append(tok)
    return out


def _negative(tok: str) -> bool:
    return len(tok) > 1 and tok[0] == "-" and (tok[1].isdigit() or tok[1] == ".")


def _check_reach(args: argparse.Namespace) -> None:
    """ReachError where the verb cannot reach its stack as asked: a verb on subnet discovery
    with no domain to look in; a scenario's new stack on subnet discovery (``up`` checks its
    own) with no explicit domain or in lockstep; a scenario attached to a running stack on
    subnet discovery with no domain to look in."""
    from maglev_tools import process

    if not hasattr(args, "discovery") or args.func is _cmd_up:
        return
    if args.func is _cmd_scenario:
        if getattr(args, "attach", False):  # (with --lockstep refused by scenario_run)
            reach.check_verb_domain(process.running_stack() is not None)
            return
        reach.check_stack_domain(False)
        if args.lockstep and reach.over_network():
            raise reach.ReachError("lockstep runs on one host: a scenario on subnet discovery "
                                   "runs in real time (leave out --lockstep)")
        return
    reach.check_verb_domain(process.running_stack() is not None)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:  # its own parser: argparse's REMAINDER drops a leading --option
        return _bench(argv[1:])
    parser = build_parser()
    args = parser.parse_args(join_negative_values(argv))
    try:
        from maglev_tools import process
        reach.apply(args)  # --domain-id, --discovery, --peers: the ROS variables they name
        process.check_domain_id()
        _check_reach(args)
        return args.func(args)
    except (CliError, process.RosEnvironmentError) as err:
        print(f"maglev {args.command}: {err}", file=sys.stderr)
        return getattr(err, "code", 1)
    except reach.ReachError as err:
        print(f"maglev {args.command}: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `maglev ... | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:  # Ctrl-C in a verb that has nothing to clean up
        return 130


if __name__ == "__main__":
    sys.exit(main())
