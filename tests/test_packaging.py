"""`pip install .` installs every package of the tree (the list in pyproject.toml is kept by
hand, because two packages are installed under other names than their folders)."""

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
