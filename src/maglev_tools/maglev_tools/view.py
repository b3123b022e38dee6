"""``maglev view``: a live web page of the running stack, served on this machine by viser
(its three.js client ships in its wheel: no network).

The page (view_page) draws the machine with the body at its true pose (magnified), plots the
six axes against their references and the coil currents over the last seconds of plant time,
shows the controller's mode and the diagnostics, and has controls that call the stack's own
services and parameters; its data come from the display topics (view_link, best effort), so
the view never slows the loop. It follows the stack ``maglev up`` recorded, says "no stack"
while there is none and joins the next one (in its domain). ``--up`` starts a stack
(``maglev up``) in a child process and stops it on exit.

Wire: ``p = sub.add_parser("view", help=HELP, description=DESCRIPTION)``,
``add_arguments(p)``, ``p.set_defaults(func=run)``; ``python -m maglev_tools.view`` runs the
same verb.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import List, Optional

from maglev_description import scene
from maglev_ros import lifeline
from maglev_tools import arg_types, process, reach

#: The verb's one-line help and its description.
HELP = ("a live web page of the stack: the machine in 3-D, plots, controls (levitate, land, "
        "steps, faults); --up starts a stack beside it")
DESCRIPTION = ("Serve a live web page of the running stack on this machine (viser; no network): "
               "the machine in 3-D with the body at its true pose (magnified), the six axes "
               "against their references and the coil currents over the last seconds, the "
               "controller's mode and the diagnostics, and controls that call the stack's own "
               "services and parameters. It follows the stack `maglev up` recorded, says \"no "
               "stack\" while there is none and joins the next one. Ctrl-C stops it.")
#: The default port (viser takes the next free one if it is taken; the URL printed says).
DEFAULT_PORT = 8080
#: How often the page is refreshed from the inbox [s].
REFRESH_S = 1.0 / 30.0
#: How long a stack started with ``--up`` gets to stop after SIGINT before SIGKILL [s].
UP_STOP_S = 20.0


_magnification = arg_types.positive_number()


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed an integer in [0, 65535]"
                                         " (0: any free port)")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--up", action="store_true",
                   help="start a stack (`maglev up`) in a child process; stopped on exit")
    p.add_argument("--lockstep", action="store_true",
                   help="with --up: the stack on simulated time (`maglev up --lockstep`)")
    p.add_argument("--log-dir", default=None, type=pathlib.Path, metavar="DIR",
                   help="with --up: write each node's output to DIR/<node>.log")
    p.add_argument("--namespace", default=None,
                   help="the stack to show (default: the recorded `maglev up`'s); with --up: "
                        "the namespace of the stack started")
    p.add_argument("--host", default="127.0.0.1", help="address to serve on (127.0.0.1)")
    p.add_argument("--port", default=DEFAULT_PORT, type=_port,
                   help=f"port to serve on ({DEFAULT_PORT}; taken: the next free one; 0: any)")
    p.add_argument("--magnification", default=scene.MAGNIFICATION, type=_magnification,
                   help=f"the body's motion drawn magnified by this factor "
                        f"({scene.MAGNIFICATION:g})")


def up_command(args: argparse.Namespace) -> List[str]:
    """The command of the child ``maglev up``: it watches this process (maglev_ros.lifeline),
    so it stops its stack even when this process is killed."""
    argv = ["up"] + (["--lockstep"] if args.lockstep else [])
    argv += ["--namespace", args.namespace] if args.namespace else []
    argv += ["--log-dir", str(args.log_dir)] if args.log_dir else []
    code = ("from maglev_ros import lifeline\nlifeline.watch()\nimport sys\n"
            "from maglev_tools import cli\nsys.exit(cli.main(sys.argv[1:]))")
    return [sys.executable, "-c", code, *argv]


def _stop_child(child: subprocess.Popen) -> Optional[int]:
    if child.poll() is None:
        child.send_signal(signal.SIGINT)
    try:
        return child.wait(timeout=UP_STOP_S)
    except subprocess.TimeoutExpired:
        child.kill()
        return child.wait()


def _serve(host: str, port: int):
    """A viser server (its banner swallowed: the verb prints its own URL); OSError if there
    can be none."""
    try:
        import viser
    except ImportError as err:
        raise OSError(f"viser is not installed ({err}); `make venv` installs it") from None

    with contextlib.redirect_stdout(io.StringIO()):
        return viser.ViserServer(host=host, port=port, label="maglev view", verbose=False)


def run(args: argparse.Namespace) -> int:
    """The verb; 0 after Ctrl-C / SIGTERM / SIGHUP, 1 with the reason when it cannot serve."""
    from maglev_tools import view_link, view_model, view_page

    process.check_domain_id()
    # a stack named by its domain (--domain-id, or on subnet discovery ROS_DOMAIN_ID) is
    # followed there: on another host no record of this one knows it
    domain = getattr(args, "domain_id", None)
    if domain is None and reach.over_network():
        domain = reach.explicit_domain()
    if not args.up and (args.lockstep or args.log_dir is not None):
        print("maglev view: --lockstep and --log-dir are options of the stack --up starts; "
              "without --up the view shows the running stack", file=sys.stderr)
        return 2
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.default_int_handler)
    child = server = link = None
    try:
        if args.up:  # before this process's environment gets the discovery settings
            child = subprocess.Popen(up_command(args), env={**os.environ,
                                                            **lifeline.environment()})
        env = process.ros_environment()  # localhost discovery; the domain comes per stack
        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
            if key in env:
                os.environ[key] = env[key]
        try:
            server = _serve(args.host, args.port)
        except OSError as err:
            print(f"maglev view: cannot serve on {args.host}:{args.port}: {err}", file=sys.stderr)
            return 1
        inbox, model = view_model.Inbox(), view_model.Model()
        link = view_link.Link(inbox, args.namespace, domain_id=domain)
        page = view_page.Page(server, link.submit, inbox.reply, magnification=args.magnification)
        link.start()
        print(f"maglev view: http://{server.get_host()}:{server.get_port()}/ "
              f"(Ctrl-C stops{' the view and its stack' if child else ''})", flush=True)
        said = model.link_text  # "no stack" until the link says more
        while True:
            now = time.monotonic()
            model.apply(inbox.take(), now)
            page.refresh(model, now)
            if model.link_text != said:  # each change of stack said once on the terminal
                said = model.link_text
                print(f"maglev view: {said}", flush=True)
            if child is not None and child.poll() is not None:
                print(f"maglev view: the stack started with --up exited ({child.returncode});"
                      " the page stays", flush=True)
                child = None
            time.sleep(REFRESH_S)
    except KeyboardInterrupt:
        pass
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_IGN)  # cleanup runs to the end
        if link is not None:
            link.stop()
        if server is not None:
            with contextlib.redirect_stdout(io.StringIO()):
                server.stop()
        if child is not None:
            code = _stop_child(child)
            print(f"maglev view: the stack stopped ({code})", flush=True)
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="maglev view", description=DESCRIPTION)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except process.RosEnvironmentError as err:
        print(f"maglev view: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
