"""arm_sim.params: validation, ROS 2 parameter files, and the shipped config/ files."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import pytest
import yaml

from arm_controller.controllers import registry
from arm_controller.controllers.config import (
    NFTSMCConfig,
    NFTSMCTDEConfig,
    PIDConfig,
    ProposedConfig,
)
from arm_controller.engines.experiment import CLI_OWNED, FILE_HONOURED, load_controller, load_plant
from arm_controller.paths import config_dir
from arm_sim import params
from arm_sim.dynamics import ArmParameters
from arm_sim.params import ConfigError, parse, read_node_file, read_parameter_file, read_shared, schema, to_parameters
from arm_sim.plant import PlantConfig

PAPER_TYPES = ("pid", "nftsmc", "nftsmc_tde", "nftsmc_arbnn")  # the laws config/ ships a file for
MODEL = {p.name for p in schema(ArmParameters)}

# (class, values, key the error must name, fragments the message must contain)
BAD = [
    (PlantConfig, {"nosuch": 1}, "nosuch", ["unknown parameter", "known:", "m1", "dt", "seed"]),
    (PlantConfig, {"m1": "heavy"}, "m1", ["'heavy'", "a float in (0, inf)"]),
    (PlantConfig, {"m1": True}, "m1", ["True", "a float"]),
    (PlantConfig, {"seed": 1.5}, "seed", ["1.5", "int in [0, inf)"]),
    (PlantConfig, {"enable_payload": 1}, "enable_payload", ["a bool"]),
    (PlantConfig, {"disturbance_bound": [0.01]}, "disturbance_bound", ["1 values", "a list of 2 floats"]),
    (PlantConfig, {"disturbance_bound": "0.01"}, "disturbance_bound", ["a list of floats, one per joint"]),
    (PlantConfig, {"m1": -1.0}, "m1", ["-1.0", "(0, inf)"]),
    (PlantConfig, {"m2": 0.0}, "m2", ["(0, inf)"]),
    (PlantConfig, {"m1": math.nan}, "m1", ["nan", "(0, inf)"]),
    (PlantConfig, {"i1": -1e-3}, "i1", ["[0, inf)"]),
    (PlantConfig, {"dt": 0.0}, "dt", ["0.0", "[1e-06, 0.01]"]),
    (PlantConfig, {"dt": -1e-4}, "dt", ["[1e-06, 0.01]"]),
    (PlantConfig, {"dt": 1.00000005e-4}, "dt", ["whole number of nanoseconds"]),
    (PlantConfig, {"duration": 0.0}, "duration", ["(0, inf)"]),
    (PlantConfig, {"lc1": 0.5}, "lc1", ["[0, l1 = 0.35]"]),
    (PlantConfig, {"disturbance_bound": [0.01, -0.01]}, "disturbance_bound", ["each in [0, inf)"]),
    (NFTSMCConfig, {"p": 15}, "p", ["15/7", "1 < p/l < 2"]),
    (NFTSMCConfig, {"p": 7}, "p", ["7/7", "1 < p/l < 2"]),
    (NFTSMCConfig, {"p": 8}, "p", ["8", "odd"]),
    (NFTSMCConfig, {"l": 8}, "l", ["8", "odd"]),
    (NFTSMCConfig, {"p": 9.0}, "p", ["int"]),
    (NFTSMCConfig, {"alpha": 1.2}, "alpha", ["1.2", "alpha > p/l = 1.286"]),
    (NFTSMCConfig, {"alpha": 9 / 7}, "alpha", ["alpha > p/l"]),
    (NFTSMCConfig, {"alpha": 0.0}, "alpha", ["(0, inf)"]),
    (NFTSMCConfig, {"trajectory": "circle"}, "trajectory", ["'circle'", "one of periodic, aperiodic"]),
    (NFTSMCConfig, {"switching": "tanh"}, "switching", ["'tanh'", "one of sign, saturation"]),
    (NFTSMCConfig, {"controller_type": "pid"}, "controller_type", ["'pid'", "nftsmc"]),
    (NFTSMCConfig, {"controller_type": "fuzzy"}, "controller_type", ["'fuzzy'", "nftsmc"]),
    (NFTSMCTDEConfig, {"tde_alignment": "forward"}, "tde_alignment", ["one of central, backward"]),
    (NFTSMCTDEConfig, {"tde_delay": 0}, "tde_delay", ["[1, 1000]"]),
    (ProposedConfig, {"nn_inputs": "both"}, "nn_inputs", ["one of state, error"]),
    (ProposedConfig, {"nn_centres": []}, "nn_centres", ["empty"]),
    (ProposedConfig, {"nn_width": -1.0}, "nn_width", ["(0, inf)"]),
    (PIDConfig, {"kp": [100.0, -1.0]}, "kp", ["[0, inf)"]),
    (PIDConfig, {"initial_velocity": "guess"}, "initial_velocity", ["one of reference, zero"]),
    (PIDConfig, {"joint_names": ["a"]}, "joint_names", ["a list of 2 strs"]),
]


@pytest.mark.parametrize(("cls", "values", "key", "fragments"), BAD,
                         ids=[f"{c.__name__}-{k}-{i}" for i, (c, _, k, _) in enumerate(BAD)])
def test_bad_values_raise_config_error_naming_key_and_allowed(cls, values, key, fragments):
    with pytest.raises(ConfigError) as info:
        parse(cls, values, "some/file.yaml")
    err = info.value
    text = str(err)
    assert err.key == key
    assert f"parameter '{key}'" in text
    assert text.startswith("some/file.yaml: ")
    assert "\n" not in text
    for fragment in fragments:
        assert fragment in text, (fragment, text)
    assert isinstance(err, ValueError)


@pytest.mark.parametrize(("cls", "values"), [
    (PlantConfig, {"m1": 3}),  # int accepted for a float, coerced
    (PlantConfig, {"dt": 1e-6}),  # closed range ends
    (PlantConfig, {"dt": 0.01}),
    (PlantConfig, {"initial_position": [0.1, 0.2]}),  # YAML list -> tuple
    (NFTSMCConfig, {"p": 11, "l": 9, "alpha": 1.3}),  # 11/9 = 1.222 < 1.3
    (NFTSMCConfig, {"p": 5, "l": 3, "alpha": 1.7}),
    (ProposedConfig, {"nn_centres": [0.0]}),
])
def test_good_values_parse(cls, values):
    obj = parse(cls, values)
    for name, value in values.items():
        got = getattr(obj, name)
        assert got == (tuple(value) if isinstance(value, list) else value)
        assert type(got) is type(getattr(cls(), name))  # coerced to the declared type
    assert isinstance(parse(PlantConfig, {"m1": 3}).m1, float)
    assert isinstance(parse(PlantConfig, {"initial_position": [0, 1]}).initial_position[0], float)


@pytest.mark.parametrize("cls", [PlantConfig, *(registry.config_class(t) for t in PAPER_TYPES)])
def test_to_parameters_round_trips(cls):
    obj = cls()
    assert parse(cls, to_parameters(obj)) == obj
    names = {p.name for p in schema(cls)}
    assert names == {f.name for f in dataclasses.fields(cls)}  # every field is a parameter
    for p in schema(cls):
        assert p.spec.description  # and documented


# --- the shipped config files ------------------------------------------------------------


def test_config_files_all_parse_and_equal_the_defaults():
    directory = config_dir()
    files = {f.name for f in directory.glob("*.yaml")}
    assert files == {"model.yaml", "plant.yaml", *(f"{t}.yaml" for t in PAPER_TYPES)}
    # The nominal model is written once, in model.yaml's '/**' section, and nowhere else.
    assert set(read_shared(directory, ArmParameters)) == MODEL
    assert list(yaml.safe_load((directory / "model.yaml").read_text())) == ["/**"]
    pairs = [("plant.yaml", "plant", PlantConfig)] + [
        (f"{t}.yaml", "controller", registry.config_class(t)) for t in PAPER_TYPES]
    kinds = {"plant": "plant", "controller": "controller"}
    for name, node, cls in pairs:
        assert not set(read_parameter_file(directory / name, node)) & MODEL, name
        values = read_node_file(directory / name, node, cls, ArmParameters)
        # Every parameter is written out (no silent default), none unknown, except those
        # arm-experiment sets itself and refuses in a file (trajectory, initial state)...
        owned = {key for (kind, key) in CLI_OWNED if kind == kinds[node]} - {k for _, k in FILE_HONOURED}
        assert set(values) == {p.name for p in schema(cls)} - owned, name
        assert owned & {"trajectory", "initial_position"}, name
        # ...and each equals the dataclass default (guards drift between files and code).
        assert parse(cls, values) == cls(), name
        raw = yaml.safe_load((directory / name).read_text())
        assert list(raw) == [node], name


def test_the_shared_model_reaches_the_configs_that_have_one(tmp_path):
    directory = tmp_path / "config"
    shutil.copytree(config_dir(), directory)
    text = (directory / "model.yaml").read_text().replace("m2: 0.85", "m2: 0.9")
    (directory / "model.yaml").write_text(text)
    assert load_plant(directory, {}).m2 == 0.9  # the plant scales it by model_error
    assert load_controller(directory, "nftsmc_tde", {}).m2 == 0.9  # type: ignore[attr-defined]
    pid = read_node_file(directory / "pid.yaml", "controller", registry.config_class("pid"), ArmParameters)
    assert set(pid) & MODEL == MODEL & {p.name for p in schema(PIDConfig)}  # none once PID has no model
    with (directory / "plant.yaml").open("a") as handle:  # a node's own value wins
        handle.write("    m2: 1.5\n")
    assert load_plant(directory, {}).m2 == 1.5
    (directory / "model.yaml").unlink()  # no shared file: the classes' defaults (Table 1)
    assert load_controller(directory, "nftsmc", {}).m2 == 0.85  # type: ignore[attr-defined]


def test_a_mistyped_shared_parameter_is_refused_not_dropped(tmp_path):
    write(tmp_path, {"/**": {"ros__parameters": {"m1": 2.0, "mass2": 0.85}}}, "model.yaml")
    path = write(tmp_path, {"controller": {"ros__parameters": {"kp": [1.0, 1.0]}}}, "pid.yaml")
    with pytest.raises(ConfigError) as info:
        read_node_file(path, "controller", PIDConfig, ArmParameters)
    assert info.value.key == "mass2" and "model.yaml" in str(info.value) and "m2" in str(info.value)


def test_config_dir_env_override(tmp_path, monkeypatch):
    monkeypatch.setenv("ARM_CONTROLLER_CONFIG_DIR", str(tmp_path))
    assert config_dir() == tmp_path
    monkeypatch.delenv("ARM_CONTROLLER_CONFIG_DIR")
    assert (config_dir() / "plant.yaml").is_file()


# --- ROS 2 parameter files ---------------------------------------------------------------


def write(tmp_path: Path, data, name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_nested_yaml_is_flattened(tmp_path):
    path = write(tmp_path, {"plant": {"ros__parameters": {"a": {"b": 1, "c": {"d": [1, 2]}}, "e": "x"}}})
    assert read_parameter_file(path, "plant") == {"a.b": 1, "a.c.d": [1, 2], "e": "x"}


def test_wildcard_section_applies_and_node_section_wins(tmp_path):
    path = write(tmp_path, {
        "/**": {"ros__parameters": {"m1": 3.0, "m2": 1.0}},
        "plant": {"ros__parameters": {"m2": 2.0}},
        "other": {"ros__parameters": {"m1": 99.0}},
    })
    assert read_parameter_file(path, "plant") == {"m1": 3.0, "m2": 2.0}
    assert read_parameter_file(path, "someone") == {"m1": 3.0, "m2": 1.0}
    cfg = params.load(PlantConfig, path, "plant", {"m2": 0.5})
    assert (cfg.m1, cfg.m2) == (3.0, 0.5)  # overrides win over the file


def test_slash_prefixed_node_name(tmp_path):
    path = write(tmp_path, {"/plant": {"ros__parameters": {"seed": 4}}})
    assert params.load(PlantConfig, path, "plant").seed == 4


@pytest.mark.parametrize(("content", "fragment"), [
    ({"controller": {"ros__parameters": {"m1": 1.0}}}, "no section for node 'plant'"),
    ("plant: [1, 2]\n", "section 'plant' has no 'ros__parameters' mapping"),
    ({"plant": {"ros__parameters": [1, 2]}}, "no 'ros__parameters' mapping"),
    ("- a\n- b\n", "expected a mapping"),
    ("plant: {ros__parameters: {m1: [1, }\n", "not valid YAML"),
])
def test_bad_files_raise_config_error_naming_the_file(tmp_path, content, fragment):
    path = write(tmp_path, content)
    with pytest.raises(ConfigError) as info:
        read_parameter_file(path, "plant")
    assert str(info.value).startswith(str(path))
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        read_parameter_file(tmp_path / "none.yaml", "plant")


def test_load_error_names_the_file(tmp_path):
    path = write(tmp_path, {"plant": {"ros__parameters": {"m1": -2.0}}})
    with pytest.raises(ConfigError) as info:
        params.load(PlantConfig, path, "plant")
    assert str(info.value).startswith(f"{path}: parameter 'm1'")


def test_a_namespaced_section_is_the_nodes_and_two_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    dt: 0.0002\n/arm/plant:\n  ros__parameters:\n    seed: 7\n"
                    "/arm/controller:\n  ros__parameters:\n    kp: [1.0, 2.0]\n")
    assert read_parameter_file(path, "plant") == {"dt": 0.0002, "seed": 7}
    path.write_text("/arm1/plant:\n  ros__parameters:\n    seed: 1\n/arm2/plant:\n  ros__parameters:\n    seed: 2\n")
    with pytest.raises(ConfigError) as info:
        read_parameter_file(path, "plant")
    assert "'/arm1/plant', '/arm2/plant'" in str(info.value) and str(path) in str(info.value)
