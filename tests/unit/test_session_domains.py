"""Test isolation (tests/conftest.py): a test session runs its nodes in a ROS_DOMAIN_ID of its
own, and with pytest-xdist (`make test` runs two workers) each worker in one of its own too,
so a unit test's in-process nodes never see the other worker's stacks. Checked on a session of
its own in a scratch directory, with this repository's conftest.py and a test that writes down
the domain it ran in."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

CONFTEST = pathlib.Path(__file__).resolve().parents[1] / "conftest.py"

PROBE = '''
import json, os, pathlib, time
import pytest

@pytest.mark.parametrize("k", range(6))
def test_probe(k):
    time.sleep(0.2)  # long enough that both workers get some
    out = pathlib.Path(os.environ["PROBE_DIR"]) / f"{k}.json"
    out.write_text(json.dumps({"worker": os.environ.get("PYTEST_XDIST_WORKER"),
                               "domain": os.environ["ROS_DOMAIN_ID"],
                               "session": os.environ["MAGLEV_TEST_SESSION_DOMAIN"]}))
'''


def _session(tmp_path, *args, domain=None):
    (tmp_path / "conftest.py").write_text(CONFTEST.read_text())
    (tmp_path / "test_probe.py").write_text(PROBE)
    out = tmp_path / "out"
    out.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("ROS_DOMAIN_ID", "MAGLEV_TEST_SESSION_DOMAIN", "PYTEST_XDIST_WORKER",
                        "PYTEST_ADDOPTS")}
    env["PROBE_DIR"] = str(out)
    if domain is not None:
        env["ROS_DOMAIN_ID"] = domain  # the user's choice
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "-o", "addopts=", *args], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return [json.loads(f.read_text()) for f in sorted(out.iterdir())]


@pytest.mark.parametrize("domain", [None, "99", "0"])
def test_two_workers_run_in_two_domains_neither_of_them_the_sessions(tmp_path, domain):
    """None: the session's domain from its pid; 99: where (d + k) mod 100 wraps; 0: the
    user's, the lowest there is."""
    rows = _session(tmp_path, "-n", "2", domain=domain)
    by_worker = {}
    for row in rows:
        by_worker.setdefault(row["worker"], set()).add(row["domain"])
    assert set(by_worker) == {"gw0", "gw1"}, rows
    assert all(len(d) == 1 for d in by_worker.values()), rows  # one domain per worker
    domains = {d for ds in by_worker.values() for d in ds}
    assert len(domains) == 2 and rows[0]["session"] not in domains, rows
    assert all(1 <= int(d) <= 100 for d in domains)
    if domain is not None:
        assert rows[0]["session"] == domain


def test_one_process_runs_in_the_sessions_own_domain(tmp_path):
    rows = _session(tmp_path, "-p", "no:xdist")
    assert {r["worker"] for r in rows} == {None}
    assert {r["domain"] for r in rows} == {rows[0]["session"]}
