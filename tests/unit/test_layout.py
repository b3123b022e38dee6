"""The layout shows the design (docs/architecture.md, "Packages and arrows"): read from the
sources with ``ast``, every import counted, those inside functions too.

- no import cycle between the product's modules;
- every arrow between packages is one of the table's, so the simulator imports neither the
  controller nor the driver, and they never import the simulator;
- in the cores (description, sim, control, driver, experiments) only a ``*_node.py`` imports
  rclpy, and a core module imports ``maglev_ros`` only as a node, as a compiled node cycle
  that takes no more of it than its rclpy-free CDR codec, or as a node's parameter table
  (``*_parameters.py``) that takes no more than the table's rows (rclpy-free: they import the
  rcl_interfaces messages of a parameter's descriptor);
- no two modules share a name.
"""

import ast
import pathlib
from collections import defaultdict

import pytest

SRC = pathlib.Path(__file__).resolve().parents[2] / "src"

#: The arrows of docs/architecture.md's table: package -> the maglev packages it may import.
ARROWS = {
    "maglev_description": set(),
    "maglev_ros": {"maglev_description"},
    "maglev_sim": {"maglev_description", "maglev_ros"},
    "maglev_control": {"maglev_description", "maglev_ros"},
    "maglev_driver": {"maglev_description", "maglev_ros"},
    "maglev_experiments": {"maglev_description", "maglev_sim", "maglev_control",
                           "maglev_driver"},
    "maglev_tools": {"maglev_description", "maglev_ros", "maglev_control", "maglev_experiments",
                     "maglev_bringup"},
    "maglev_bringup": set(),
}
CORES = ("maglev_description", "maglev_sim", "maglev_control", "maglev_driver",
         "maglev_experiments")
#: The compiled node cycles, and what of maglev_ros they may take.
NODE_CYCLES = {"maglev_control.node_cycle", "maglev_driver.driver_cycle", "maglev_sim.plant_cycle"}
CYCLE_TAKES = {"maglev_ros.cdr_compiled"}
#: What of maglev_ros a node's parameter table may take.
TABLE_TAKES = {"maglev_ros.parameters", "maglev_ros.scheduling", "maglev_ros.display_parameters"}


def modules(src: pathlib.Path = SRC):
    """{dotted name: path} of every module of the packages under ``src``."""
    out = {}
    for package in sorted(p for p in src.iterdir() if (p / p.name).is_dir()):
        root = package / package.name
        for path in sorted(root.rglob("*.py")):
            parts = path.relative_to(package).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(name: str, path: pathlib.Path, known) -> set:
    """The modules of ``known`` (and other top-level names) that ``path`` imports anywhere."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            for a in node.names:  # `from pkg import module` imports the module
                out.add(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base)
    # each as the deepest module of ``known`` it names (`import a.b.c` runs a.b.c), else as is
    resolved = {_known(d, known) or d for d in out}
    return resolved - {name}


def _known(dotted: str, known):
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in known:
            return ".".join(parts[:k])
    return None


def graph(src: pathlib.Path = SRC):
    mods = modules(src)
    return {n: imports(n, p, mods) for n, p in mods.items()}, mods


def cycles(edges) -> list:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in edges:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, ()):
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


@pytest.fixture(scope="module")
def product():
    return graph()


def test_every_package_of_the_table_is_read(product):
    _, mods = product
    assert {m.split(".")[0] for m in mods} == set(ARROWS)


def test_no_import_cycle_between_the_products_modules(product):
    edges, mods = product
    internal = {n: {d for d in ds if d in mods} for n, ds in edges.items()}
    assert cycles(internal) == []


def arrows(edges, mods):
    """{package: the maglev packages its modules import}."""
    found = defaultdict(set)
    for n, ds in edges.items():
        for d in ds:
            if d in mods and d.split(".")[0] != n.split(".")[0]:
                found[n.split(".")[0]].add(d.split(".")[0])
    return found


def wrong_arrows(found):
    """The arrows the table does not have, {package: [packages]}."""
    return {p: sorted(found[p] - ARROWS.get(p, set())) for p in found
            if found[p] - ARROWS.get(p, set())}


def test_every_arrow_between_packages_is_one_of_the_table(product):
    found = arrows(*product)
    assert wrong_arrows(found) == {}
    for core in ("maglev_control", "maglev_driver"):
        assert "maglev_sim" not in found[core]
    assert not {"maglev_control", "maglev_driver"} & found["maglev_sim"]


def test_in_the_cores_only_nodes_import_rclpy_and_maglev_ros(product):
    edges, mods = product
    for n, ds in edges.items():
        if n.split(".")[0] not in CORES:
            continue
        node = mods[n].name.endswith("_node.py")
        ros = {d for d in ds if d.split(".")[0] in ("rclpy", "maglev_ros")}
        if node:
            continue
        if n in NODE_CYCLES:
            assert ros <= CYCLE_TAKES, (n, ros)
        elif mods[n].name.endswith("_parameters.py"):
            assert ros <= TABLE_TAKES, (n, ros)
        else:
            assert not ros, (n, ros)


def test_no_two_modules_share_a_name(product):
    _, mods = product
    names = defaultdict(list)
    for n, path in mods.items():
        if path.name != "__init__.py":
            names[path.stem].append(n)
    assert {k: v for k, v in names.items() if len(v) > 1} == {}


def test_the_checks_find_a_cycle_through_a_function_level_import_and_a_wrong_arrow(tmp_path):
    """The checks can fail: two modules of a package importing each other, one of them inside a
    function, as faults.py and process_faults.py did; and a simulator that imports the
    controller."""
    a = tmp_path / "maglev_tools" / "maglev_tools"
    a.mkdir(parents=True)
    (a / "__init__.py").write_text("")
    (a / "matrix.py").write_text("def rows():\n    from maglev_tools.rows import CASES\n")
    (a / "rows.py").write_text("from maglev_tools import matrix, bag\nCASES = ()\n")
    (a / "bag.py").write_text("")
    s = tmp_path / "maglev_sim" / "maglev_sim"
    s.mkdir(parents=True)
    (s / "__init__.py").write_text("")
    (s / "loop.py").write_text("import numpy\nfrom maglev_control.controller import X\n")
    c = tmp_path / "maglev_control" / "maglev_control"
    c.mkdir(parents=True)
    (c / "__init__.py").write_text("")
    (c / "controller.py").write_text("X = 1\n")
    edges, mods = graph(tmp_path)
    assert edges["maglev_tools.rows"] >= {"maglev_tools.matrix", "maglev_tools.bag"}
    assert edges["maglev_sim.loop"] == {"numpy", "maglev_control.controller"}
    internal = {n: {d for d in ds if d in mods} for n, ds in edges.items()}
    assert cycles(internal) == [["maglev_tools.matrix", "maglev_tools.rows"]]
    assert wrong_arrows(arrows(edges, mods)) == {"maglev_sim": ["maglev_control"]}


#: The longest a node module may be: a node is its core's adapter (its table, its services,
#: its timers), its cycle the loop skeleton's and its core's (maglev_ros.sample_loop).
NODE_LINES = 450


def test_every_node_module_is_an_adapter_of_at_most_450_lines(product):
    _, mods = product
    nodes = {n: p for n, p in mods.items() if p.name.endswith("_node.py")}
    assert len(nodes) == 3
    long = {n: len(p.read_text().splitlines()) for n, p in nodes.items()}
    assert {n: k for n, k in long.items() if k > NODE_LINES} == {}
