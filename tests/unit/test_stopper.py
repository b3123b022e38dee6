"""maglev_tools.stopper: a process stopped for a set time is stopped meanwhile and runs again
after it; bad arguments are refused and stop nothing."""

import subprocess
import sys
import threading

from maglev_tools import stopper


def state(pid: int) -> str:
    """The process state letter of /proc/<pid>/stat (T: stopped)."""
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0]


def test_the_process_is_stopped_for_the_time_and_runs_again_after_it():
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        seen, length = [], []
        t = threading.Thread(target=lambda: length.append(stopper.stop_for(child.pid, 0.5)))
        t.start()
        while t.is_alive():
            seen.append(state(child.pid))
        t.join()
        assert "T" in seen  # stopped meanwhile
        assert state(child.pid) != "T"  # and continued
        assert length[0] >= 0.5  # the measured length covers the sleep
    finally:
        child.kill()
        child.wait()


def test_bad_arguments_are_refused_with_the_value_and_stop_nothing(capsys):
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        for args in ([], [str(child.pid)], [str(child.pid), "nan"], [str(child.pid), "-1"],
                     [str(child.pid), "1e9"], ["x", "0.1"]):
            assert stopper.main(args) == 2, args
            assert state(child.pid) != "T"
        err = capsys.readouterr().err
        assert "SECONDS = -1.0: must be in [0, 3600)" in err
    finally:
        child.kill()
        child.wait()
