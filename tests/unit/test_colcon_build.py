"""src/ builds with colcon as on a ROS install, and ``ros2 run`` would find what ``maglev`` runs.

``colcon build`` (colcon-core and colcon-ros from requirements.txt) runs with this venv's python
(``sys.executable``: colcon runs each setup.py with the interpreter that runs colcon) in an
isolated environment (no ROS setup sourced, no AMENT_PREFIX_PATH, a scratch HOME and COLCON_HOME)
and with its build, install and log folders in a temporary directory. The ament_python build type
needs nothing from ament_package (that is for ament_cmake packages). colcon writes nothing into
the source tree (setup.py's egg-info goes to --build-base), so it builds src/ where it is; the
last test checks that no build output appeared in the repository.
"""

import configparser
import os
import pathlib
import subprocess
import sys
import time

import pytest

from maglev_tools import process

REPO = pathlib.Path(__file__).resolve().parents[2]
SRC = REPO / "src"
PACKAGES = ("maglev_description", "maglev_ros", "maglev_sim", "maglev_control", "maglev_driver",
            "maglev_experiments", "maglev_bringup", "maglev_tools")
PYTHON_DIR = f"python{sys.version_info.major}.{sys.version_info.minor}"


def _build_outputs_in_repo():
    """What a build could leave in the checkout: build/, install/, log/, *.egg-info."""
    found = set()
    for root, dirs, _ in os.walk(REPO):
        rel = pathlib.Path(root).relative_to(REPO)
        if rel == pathlib.Path("."):
            dirs[:] = [d for d in dirs if d not in (".git", ".venv", ".venv-constraints")]
        for d in list(dirs):
            if d in ("build", "install", "log") or d.endswith(".egg-info"):
                found.add(str(rel / d))
                dirs.remove(d)
            elif d in ("__pycache__", ".pytest_cache"):
                dirs.remove(d)
    return found


def _isolated_env(tmp: pathlib.Path):
    (tmp / "home").mkdir(exist_ok=True)
    return {
        "PATH": os.defpath,
        "HOME": str(tmp / "home"),  # no ~/.colcon, no ~/.pydistutils.cfg of the user
        "COLCON_HOME": str(tmp / "colcon_home"),
        "LANG": "C.UTF-8",
        "LC_ALL": "C.UTF-8",
        "PYTHONNOUSERSITE": "1",
        "PYTHONDONTWRITEBYTECODE": "1",
    }


@pytest.fixture(scope="module")
def colcon_build(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("colcon")
    before = _build_outputs_in_repo()
    cmd = [sys.executable, "-m", "colcon", "--log-base", str(tmp / "log"), "build",
           "--base-paths", str(SRC), "--build-base", str(tmp / "build"),
           "--install-base", str(tmp / "install"), "--event-handlers", "console_direct+"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=tmp, env=_isolated_env(tmp), stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=240)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, f"colcon build failed ({proc.returncode}):\n{proc.stdout}"
    print(f"colcon build: {elapsed:.1f} s")
    return {"install": tmp / "install", "output": proc.stdout, "before": before,
            "elapsed": elapsed}


def test_colcon_builds_every_package_as_ament_python(colcon_build):
    out = colcon_build["output"]
    log = (colcon_build["install"].parent / "log" / "latest_build" / "logger_all.log").read_text()
    for pkg in PACKAGES:
        assert f"Finished <<< {pkg} " in out, out
        assert f"'{SRC / pkg}' with build type 'ament_python'" in log, pkg
    install = colcon_build["install"]
    for pkg in PACKAGES:
        share = install / pkg / "share"
        assert (share / "ament_index" / "resource_index" / "packages" / pkg).is_file(), pkg
        assert (share / pkg / "package.xml").is_file(), pkg
    # the run dependencies come from package.xml, i.e. colcon-ros read it (ament_python)
    deps = (install / "maglev_sim" / "share" / "colcon-core" / "packages" / "maglev_sim")
    assert {"maglev_description", "maglev_ros"} <= set(deps.read_text().split(":"))


def test_the_maglev_command_is_installed_by_maglev_tools(colcon_build):
    script = colcon_build["install"] / "maglev_tools" / "lib" / "maglev_tools" / "maglev"
    assert script.is_file() and os.access(script, os.X_OK)


@pytest.mark.parametrize("package,executable", process.NODES)
def test_the_nodes_are_installed_where_ros2_run_finds_them(colcon_build, package, executable):
    install = colcon_build["install"]
    script = install / package / "lib" / package / executable
    assert script.is_file(), f"{script} missing"
    assert os.access(script, os.X_OK)
    assert script.read_text().splitlines()[0] == f"#!{sys.executable}"
    # same entry point as the editable install that `maglev run | up` uses
    egg_info, = (install / package / "lib" / PYTHON_DIR / "site-packages").glob(
        f"{package}-*.egg-info")
    entry_points = configparser.ConfigParser()
    entry_points.read(egg_info / "entry_points.txt")
    assert entry_points["console_scripts"][executable] == process.entry_point(
        package, executable).value


def test_the_installed_node_modules_import_from_the_install_tree(colcon_build):
    install = colcon_build["install"]
    site = [str(install / p / "lib" / PYTHON_DIR / "site-packages") for p in PACKAGES]
    modules = [process.entry_point(p, e).module for p, e in process.NODES]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n"
            "    print(importlib.import_module(m).__file__)\n")
    env = dict(_isolated_env(install.parent), PYTHONPATH=os.pathsep.join(site))
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=install,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout
    files = proc.stdout.split()
    assert len(files) == len(modules)
    for f in files:
        assert pathlib.Path(f).is_relative_to(install), f


def test_the_parameter_file_and_the_launch_file_are_installed(colcon_build):
    share = colcon_build["install"] / "maglev_bringup" / "share" / "maglev_bringup"
    params = share / "config" / process.config_path().name
    assert params.is_file()
    assert params.read_bytes() == (SRC / "maglev_bringup" / "config" / "maglev.yaml").read_bytes()
    launch = share / "launch" / "maglev.launch.py"
    assert launch.is_file()
    assert launch.read_bytes() == (SRC / "maglev_bringup" / "launch" /
                                   "maglev.launch.py").read_bytes()


def test_the_build_leaves_nothing_in_the_repository(colcon_build):
    assert _build_outputs_in_repo() <= colcon_build["before"]
