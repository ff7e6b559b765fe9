from pathlib import Path

import pytest
from pydantic import ValidationError

from gen2real.config import PROFILES, load_config
from gen2real.config.loader import CONFIG_DIR, _read_yaml
from gen2real.errors import ConfigError

pytestmark = pytest.mark.smoke


@pytest.mark.parametrize("profile", PROFILES)
def test_every_profile_loads(profile):
    cfg = load_config(profile)
    assert cfg.scene.camera.width >= 16


def test_profiles_only_change_sizes_and_counts():
    # A profile may not switch a backend or method: that would change code paths.
    for profile in PROFILES:
        data = _read_yaml(CONFIG_DIR / "profiles" / f"{profile}.yaml")

        def walk(d, prefix=""):
            for k, v in d.items():
                if isinstance(v, dict):
                    yield from walk(v, f"{prefix}{k}.")
                else:
                    yield f"{prefix}{k}", v

        for key, value in walk(data):
            assert not key.endswith(("backend", "method")), f"{profile} sets {key}"
            assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{profile}: {key}={value!r}"


def test_dotted_override_sets_a_nested_key():
    cfg = load_config("quick", ["scene.camera.width=200", "collision.threshold=0.2"])
    assert cfg.scene.camera.width == 200
    assert cfg.collision.threshold == 0.2
    assert load_config("quick").collision.threshold == 0.1  # profile value untouched


def test_override_parses_yaml_values():
    cfg = load_config("quick", ["scene.placement.x_range=[-0.01, 0.02]", "scene.render.shadows=true"])
    assert cfg.scene.placement.x_range == (-0.01, 0.02)
    assert cfg.scene.render.shadows is True


@pytest.mark.parametrize(
    ("override", "names"),
    [
        ("scene.camera.widht=3", ["scene.camera.widht", "width"]),
        ("scen.camera=1", ["'scen'", "scene"]),
        ("depth.noise=0.02", ["depth.noise", "mono_sim"]),
    ],
)
def test_unknown_key_is_named(override, names):
    with pytest.raises(ConfigError) as exc:
        load_config("quick", [override])
    for n in names:
        assert n in str(exc.value)


def test_wrong_type_is_named():
    with pytest.raises(ConfigError, match=r"scene\.camera\.width"):
        load_config("quick", ["scene.camera.width=wide"])


def test_invalid_range_is_an_error():
    with pytest.raises(ConfigError, match="x_range"):
        load_config("quick", ["scene.placement.x_range=[0.1, -0.1]"])


def test_malformed_override_and_unknown_profile():
    with pytest.raises(ConfigError, match=r"key\.sub=value"):
        load_config("quick", ["scene.camera.width"])
    with pytest.raises(ConfigError, match=r"unknown profile 'fast'.*quick"):
        load_config("fast")


def test_unknown_key_in_a_file_is_named(tmp_path: Path):
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "mine.yaml").write_text("scene:\n  camera:\n    fov: 40\n")
    with pytest.raises(ConfigError, match=r"scene\.camera\.fov.*fovy_deg"):
        load_config("mine", config_dir=tmp_path)
    (tmp_path / "profiles" / "mine.yaml").write_text("scene: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config("mine", config_dir=tmp_path)


def test_config_is_immutable_and_canonical():
    a, b = load_config("default"), load_config("default")
    assert a.digest() == b.digest()
    assert a.scene.digest() != load_config("default", ["scene.camera.width=321"]).scene.digest()
    with pytest.raises(ValidationError):
        a.scene.camera.width = 5  # type: ignore[misc]
