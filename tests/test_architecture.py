"""The house rules of docs/architecture.md, checked on the source."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = ["fractional", "fosmc", "position_loop", "mixer", "pid", "trajectories", "frames",
        "model", "controller"]


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_control_core_is_pure():
    for name in CORE:
        mods = imports_of(ROOT / "fosmc_link" / f"{name}.py")
        bad = {m for m in mods if m.split(".")[0] in
               ("jsbsim", "sitl", "pymavlink", "socket", "subprocess", "select")}
        assert not bad, f"fosmc_link/{name}.py imports {bad}"


def test_simulator_never_imports_the_control_law():
    for path in (ROOT / "sitl").glob("*.py"):
        mods = imports_of(path)
        bad = {m for m in mods if m.startswith("fosmc_link")
               and m not in ("fosmc_link.link", "fosmc_link.csvfloats")}
        assert not bad, f"{path.name} imports {bad}"


def test_the_benchmarks_need_no_test_extras():
    """`pip install .` gives what `python benchmarks/<name>.py` needs: no benchmark imports
    pytest or the pytest plugin (fosmc_link.testing), and the modules they use import
    without pytest (checked in a process where importing pytest fails)."""
    import subprocess
    import sys

    for path in (ROOT / "benchmarks").glob("*.py"):
        bad = {m for m in imports_of(path) if m.split(".")[0] == "pytest"
               or m == "fosmc_link.testing"}
        assert not bad, f"benchmarks/{path.name} imports {bad}"
    code = ("import sys; sys.modules['pytest'] = None\n"
            "import fosmc_link.cli, fosmc_link.flight, fosmc_link.plots, fosmc_link.offboard\n"
            "import sitl.bridge\n"
            "from fosmc_link.mission import prepare_mission\n"
            "prepare_mission('paper-example-2', duration_s=1.0)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
