"""The house's rules (docs/architecture.md), checked on the source by import-linter's
contracts in pyproject.toml, and a proof that the contracts can fail."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from patience import patience_s

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fosmc_link", "sitl")


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """import-linter on the packages under `root` (they shadow the installed ones)."""
    code = ("import sys; sys.path.insert(0, sys.argv[1]); from importlinter.cli import "
            "lint_imports_command as c; c(['--config', sys.argv[1] + '/pyproject.toml',"
            " '--no-cache'])")
    return subprocess.run([sys.executable, "-c", code, str(root)], capture_output=True,
                          text=True, timeout=patience_s(300), cwd=root)


def _copy_tree(dst: Path) -> None:
    for name in PACKAGES:
        shutil.copytree(ROOT / name, dst / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "aircraft", dst / "fosmc_aircraft",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")


def test_the_import_contracts_hold():
    pytest.importorskip("importlinter")
    proc = lint_imports(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout


@pytest.mark.parametrize("victim, bad_import, contract", [
    ("sitl/faults.py", "import fosmc_link.control.mixer", "The simulator never imports"),
    ("fosmc_link/control/mixer.py", "import socket", "The control core is pure"),
    ("fosmc_link/control/model.py", "import fosmc_link.transport.base", "Layers"),
    ("fosmc_link/experiment/result.py", "import fosmc_link.experiment.plots", "No cycles"),
])
def test_a_wrong_import_breaks_a_contract(tmp_path, victim, bad_import, contract):
    pytest.importorskip("importlinter")
    _copy_tree(tmp_path)
    target = tmp_path / victim.replace("aircraft/", "fosmc_aircraft/")
    target.write_text(target.read_text() + f"\n{bad_import}  # noqa\n")
    proc = lint_imports(tmp_path)
    assert proc.returncode != 0, proc.stdout
    broken = [line for line in proc.stdout.splitlines() if line.endswith("BROKEN")]
    assert any(line.startswith(contract) for line in broken), proc.stdout


def test_the_benchmarks_need_no_test_extras():
    """`pip install .` gives what `python benchmarks/<name>.py` needs: no benchmark imports
    pytest or the pytest plugin (fosmc_link.testing), and the modules they use import
    without pytest (checked in a process where importing pytest fails)."""
    for path in (ROOT / "benchmarks").glob("*.py"):
        bad = {m for m in imports_of(path) if m.split(".")[0] == "pytest"
               or m == "fosmc_link.testing"}
        assert not bad, f"benchmarks/{path.name} imports {bad}"
    code = ("import sys; sys.modules['pytest'] = None\n"
            "import fosmc_link.cli, fosmc_link.experiment.flight, fosmc_link.offboard\n"
            "import sitl.bridge\n"
            "from fosmc_link.experiment.spec import prepare_mission\n"
            "prepare_mission('paper-example-2', duration_s=1.0)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=patience_s(60), cwd=ROOT)
    assert proc.returncode == 0, proc.stderr


def test_an_in_process_flight_never_loads_mavlink():
    """The in-process runner composes the controller and the simulator without the link,
    and a flight without figures never imports matplotlib, nor one without turbulence scipy,
    nor any flight pandas (each a second of start-up)."""
    code = ("import sys\n"
            "from fosmc_link.experiment.flight import fly_in_process\n"
            "from fosmc_link.experiment.spec import prepare_mission\n"
            "fly_in_process(prepare_mission('paper-example-2', duration_s=0.1))\n"
            "print(sorted(m for m in sys.modules if m.startswith(('pymavlink', "
            "'fosmc_link.transport', 'fosmc_link.offboard', 'fosmc_link.protocol.mavlink', "
            "'matplotlib', 'scipy', 'pandas'))))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=patience_s(120), cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


def test_no_product_module_over_400_lines():
    """Small modules with one job each (CONTRIBUTING.md): a module past 400 lines is split."""
    long = {str(p.relative_to(ROOT)): n for top in ("fosmc_link", "sitl", "aircraft")
            for p in (ROOT / top).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long
