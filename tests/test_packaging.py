"""`pip install .` installs every package of the tree (the list in pyproject.toml is kept by
hand, because two packages are installed under other names than their folders), and the
modules it compiles (setup.py) are modules of those packages, each typed one (a .pxd beside
it) with every typed function compared across the builds by CI (.ci/typed_floats.py)."""

import importlib.util
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDER_NAMES = {"fosmc_aircraft": "aircraft", "fosmc_missions": "missions",
                "fosmc_campaigns": "campaigns"}


def test_every_package_of_the_tree_is_installed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    assert config["package-dir"] == FOLDER_NAMES
    in_tree = set()
    for top in ("fosmc_link", "sitl"):
        for init in (ROOT / top).rglob("__init__.py"):
            in_tree.add(".".join(init.parent.relative_to(ROOT).parts))
    in_tree |= set(FOLDER_NAMES)
    assert in_tree == listed, (f"missing from pyproject.toml: {sorted(in_tree - listed)}; "
                               f"listed but absent: {sorted(listed - in_tree)}")


def test_the_compiled_modules_are_modules_of_the_installed_packages():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]
    compiled = config["fosmc-link"]["compiled"]
    assert compiled and compiled == sorted(set(compiled))
    packages = set(config["setuptools"]["packages"])
    for path in compiled:
        assert path.endswith(".py") and not path.endswith("__init__.py"), path
        assert (ROOT / path).is_file(), f"pyproject.toml compiles {path}, which is not in the tree"
        assert ".".join(Path(path).parent.parts) in packages, path


def _typed_checks() -> set[tuple[str, str]]:
    """The (module, function) pairs that .ci/typed_floats.py compares across the builds."""
    spec = importlib.util.spec_from_file_location("_typed_floats", ROOT / ".ci/typed_floats.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return {(m, f) for m, f, _ in module.TYPED}


def test_every_pxd_types_a_compiled_module_and_ci_compares_each_typed_function():
    compiled = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["fosmc-link"][
        "compiled"])
    declared = set()
    pxds = sorted(p for top in ("fosmc_link", "sitl") for p in (ROOT / top).rglob("*.pxd"))
    assert pxds
    for pxd in pxds:
        text = pxd.read_text()
        source = pxd.with_suffix(".py")
        if not source.exists():  # a helper of inline C functions, cimported by the others
            assert re.findall(r"^cdef inline ", text, re.M) and not re.findall(
                r"^cpdef ", text, re.M), pxd
            continue
        rel = source.relative_to(ROOT).as_posix()
        assert rel in compiled, f"{pxd.name} types {rel}, which the build does not compile"
        module = rel.removesuffix(".py").replace("/", ".")
        python = source.read_text()
        for name in re.findall(r"^cpdef \w+ (\w+)\(", text, re.M):
            assert re.search(rf"^def {name}\(", python, re.M), f"{pxd}: no def {name} in {rel}"
            declared.add((module, name))
    assert declared == _typed_checks(), (
        "typed but not compared by .ci/typed_floats.py: "
        f"{sorted(declared - _typed_checks())}; compared but not typed: "
        f"{sorted(_typed_checks() - declared)}")
