"""`pip install .` installs every package of the tree (the list in pyproject.toml is kept by
hand, because two packages are installed under other names than their folders), and the
modules it compiles (setup.py) are modules of those packages."""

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
