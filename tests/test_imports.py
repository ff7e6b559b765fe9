"""Every module of the project imports, and the domain library never imports Prefect (DESIGN.md:
layers), checked in a fresh interpreter so that no other test's imports leak in."""

import json
import subprocess
import sys

import pytest

from tests.conftest import REPO

pytestmark = pytest.mark.smoke

LIBRARY = ("gen2real", "artifacts_schema")  # may not import Prefect
PACKAGES = (*LIBRARY, "tasks", "flows", "benchmarks")

_IMPORT_ALL = """
import importlib, json, pkgutil, sys


def walk(package):
    root = importlib.import_module(package)
    return [package] + [info.name for info in pkgutil.walk_packages(root.__path__, package + ".")]


def import_all(names):
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as e:  # report them all, not the first
            failed[name] = f"{type(e).__name__}: {e}"


library, others = sys.argv[1].split(","), sys.argv[2].split(",")
failed = {}
names = [n for p in library for n in walk(p)]
import_all(names)
prefect = sorted(m for m in sys.modules if m == "prefect" or m.startswith("prefect."))
rest = [n for p in others for n in walk(p)]
import_all(rest)
print(json.dumps({"library": names, "modules": names + rest, "failed": failed, "prefect": prefect}))
"""


@pytest.fixture(scope="module")
def imported() -> dict:
    """One fresh interpreter imports the library's modules, notes the Prefect modules loaded by then,
    then imports the rest: ``{"library", "modules": [names], "failed": {name: error}, "prefect": [...]}``."""
    others = [p for p in PACKAGES if p not in LIBRARY]
    out = subprocess.run([sys.executable, "-c", _IMPORT_ALL, ",".join(LIBRARY), ",".join(others)], cwd=REPO,
                         capture_output=True, text=True, timeout=300, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_domain_library_imports_without_prefect(imported):
    assert len(imported["library"]) > 20
    assert imported["prefect"] == [], f"the library imports Prefect: {imported['prefect']}"


def test_every_module_imports(imported):
    assert {m.split(".")[0] for m in imported["modules"]} == set(PACKAGES)
    assert not imported["failed"], imported["failed"]
