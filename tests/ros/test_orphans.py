"""No node outlives what started it: SIGKILL of `maglev up`, or of a process that holds a stack
(as a test fixture or a script does), ends every node process within a second or two (the nodes
watch their starter: maglev_ros.lifeline)."""

import os
import signal
import subprocess
import sys
import textwrap
import time

MAGLEV = [sys.executable, "-m", "maglev_tools.cli"]


def _children_of(pid):
    """The pids of the live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(entry))
    return out


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_gone(pids, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.05)
    return [p for p in pids if _alive(p)]


def _nodes_started_by(proc, n=3, timeout_s=60.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        kids = _children_of(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.1)
    raise AssertionError(f"{proc.pid} started {_children_of(proc.pid)}, not {n} nodes")


def test_sigkill_of_maglev_up_ends_its_nodes(tmp_path):
    ns = f"/orph{os.getpid()}"
    proc = subprocess.Popen(MAGLEV + ["up", "--namespace", ns, "--log-dir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:
            if line.startswith("driver active"):
                break
        nodes = _nodes_started_by(proc)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    left = _wait_gone(nodes, 2.0)
    assert not left, f"node processes {left} outlived maglev up by 2 s"
    # the verbs that find the recorded stack gone say so
    r = subprocess.run(MAGLEV + ["step", "z", "10um"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1 and "no longer running" in r.stderr, r.stderr


def test_sigkill_of_a_process_holding_a_stack_ends_its_nodes(tmp_path):
    holder = textwrap.dedent(f"""
        import sys, time
        from maglev_tools import process
        stack = process.Stack(domain_id={int(os.environ["ROS_DOMAIN_ID"])}, lockstep=True,
                              namespace="/holder{os.getpid()}", log_dir=__import__("pathlib")
                              .Path({str(tmp_path)!r}))
        stack.start()
        print("started", flush=True)
        time.sleep(600)
    """)
    proc = subprocess.Popen([sys.executable, "-c", holder], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "started"
        nodes = _nodes_started_by(proc)
        time.sleep(1.0)  # well into their start-up (imports, rclpy.init)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    left = _wait_gone(nodes, 2.0)
    assert not left, f"node processes {left} outlived their starter by 2 s"
