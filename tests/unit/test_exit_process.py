"""maglev_ros.node_main.exit_process: a node's process ends with its main's code and without the
C exit handlers (where Fast DDS's static participant factory crashed a cleanly shut-down node),
its output flushed first. Checked on a child process: its exit status, its pipes, and that a
handler registered to run at exit did not run."""

import subprocess
import sys

import pytest

CHILD = ("import atexit\n"
         "from maglev_ros import node_main\n"
         "atexit.register(lambda: print('exit handler ran', flush=True))\n"
         "print('out', end='')\n"
         "print('err', end='', file=sys.stderr)\n"
         "node_main.exit_process({code})\n")


@pytest.mark.parametrize("code, status", [(0, 0), (3, 3), (None, 0), ("refused", 1)])
def test_the_process_ends_with_the_code_its_output_flushed_and_no_exit_handler(code, status):
    r = subprocess.run([sys.executable, "-c", "import sys\n" + CHILD.format(code=repr(code))],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == status, r.stderr
    assert r.stdout == "out" and r.stderr == "err"  # block-buffered pipes, flushed
