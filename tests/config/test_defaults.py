"""The schema is the one source of defaults, and every key is documented."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel
from typer.testing import CliRunner

from flows.cli import app
from gen2real.config import (
    CONFIG_DIR,
    PROFILES,
    Gen2RealConfig,
    config_entries,
    config_models,
    format_value,
    load_config,
    render_config,
    schema,
)

pytestmark = pytest.mark.smoke

REPO = Path(__file__).resolve().parents[2]


def _all_schema_models() -> set[type[BaseModel]]:
    out, stack = set(), [schema._Config]
    while stack:
        for sub in stack.pop().__subclasses__():
            out.add(sub)
            stack.append(sub)
    return out


def test_every_model_of_the_schema_is_reachable_from_the_root():
    # A model defined but used nowhere (or reachable only through a type the walk misses)
    # would escape the description test below and `gen2real config`. A base class of a reachable
    # model (PIOMTrainingConfig) is reached through it: its fields are the subclass's.
    reached = set(config_models())
    bases = {b for m in reached for b in m.__mro__[1:] if b in _all_schema_models()}
    assert reached | bases == _all_schema_models()


@pytest.mark.parametrize("model", config_models(), ids=lambda m: m.__name__)
def test_every_field_has_a_description(model: type[BaseModel]):
    missing = [name for name, f in model.model_fields.items() if not (f.description or "").strip()]
    assert not missing, f"{model.__name__}: fields without a description: {missing}"


def test_defaults_live_only_in_the_schema():
    # The default profile is empty: load_config("default") is the schema's defaults, and no
    # base YAML file sits beside the profiles to be mistaken for (or drift from) them.
    assert load_config("default") == Gen2RealConfig()
    assert not (CONFIG_DIR / "gen2real.yaml").exists()


@pytest.mark.parametrize("profile", PROFILES)
def test_a_profile_only_changes_the_keys_it_names(profile):
    data = yaml.safe_load((CONFIG_DIR / "profiles" / f"{profile}.yaml").read_text()) or {}

    def leaves(d, prefix=""):
        for k, v in d.items():
            yield from leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]

    named = set(leaves(data))
    default = {e.key: e.value for e in config_entries(Gen2RealConfig())}
    changed = {e.key for e in config_entries(load_config(profile)) if e.value != default[e.key]}
    assert changed <= named
    if profile == "quick":  # the keys the old base file lacked are set by the profile and take effect
        assert {"parse.hand.init_candidates", "align.camera.refine_points"} <= changed


def test_entries_cover_every_key_once_and_sections_precede_their_keys():
    entries = config_entries(load_config("quick"))
    keys = [e.key for e in entries]
    assert len(keys) == len(set(keys))
    leaf_keys = {e.key for e in entries if not e.section}
    dump = load_config("quick").model_dump(mode="json")

    def flat(d, prefix=""):
        for k, v in d.items():
            yield from flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]

    assert leaf_keys == set(flat(dump))
    sections = {e.key: i for i, e in enumerate(entries) if e.section}
    for i, e in enumerate(entries):
        parent = e.key.rpartition(".")[0]
        if parent:
            assert sections[parent] < i, e.key


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (None, "null"),
        (True, "true"),
        ("5", '"5"'),  # a string YAML would read as a number
        ("off", '"off"'),  # YAML 1.1 reads off as false
        ("mono-sim", "mono-sim"),
        (1e-05, "1.0e-05"),  # PyYAML reads 1e-05 as a string
        ([0.5, 2.0], "[0.5, 2.0]"),
        ({"shape": "box", "xy": [1.0, 2]}, "{shape: box, xy: [1.0, 2]}"),
    ],
)
def test_format_value_reads_back_as_the_same_value(value, text):
    assert format_value(value) == text
    assert yaml.safe_load(text) == value


@pytest.mark.parametrize("profile", PROFILES)
def test_every_printed_value_round_trips_through_set(profile):
    cfg = load_config(profile)
    overrides = [f"{e.key}={format_value(e.value)}" for e in config_entries(cfg) if not e.section]
    assert load_config("default", overrides) == cfg


def test_render_shows_key_value_and_description():
    text = render_config(load_config("quick", ["scene.camera.width=64"]))
    line = next(ln for ln in text.splitlines() if ln.startswith("scene.camera.width "))
    assert line.split()[:2] == ["scene.camera.width", "64"]
    assert line.endswith("px, image width")
    assert "[scene.camera]  the camera of the first frame and of the video" in text


def test_cli_prints_the_resolved_config_as_json():
    proc = subprocess.run(
        [sys.executable, "-m", "flows.cli", "config", "--profile", "quick", "--set", "scene.camera.width=64", "--json"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["scene"]["camera"]["width"] == 64
    assert doc == load_config("quick", ["scene.camera.width=64"]).model_dump(mode="json")


def test_cli_text_and_errors():
    runner = CliRunner()
    res = runner.invoke(app, ["config", "--profile", "paper", "--set", "evaluate.trials=7"])
    assert res.exit_code == 0, res.output
    assert res.output == render_config(load_config("paper", ["evaluate.trials=7"]))
    res = runner.invoke(app, ["config", "--set", "scene.camera.widht=3"])
    assert res.exit_code == 2
    assert "scene.camera.widht" in res.output and "width" in res.output
