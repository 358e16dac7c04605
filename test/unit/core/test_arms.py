"""arm_controller.arms and ``arm-experiment --arm``: choosing an arm, and every bad one refused with one line.

Each bad URDF (a prismatic or a floating joint, a tree, a NaN, a link without inertia),
a URDF whose joint names disagree with the laws' parameter files, an arm the laws cannot
run yet (the 6-joint UR5e; a 2-joint arm that is not the paper's) and an unknown name are
one line on stderr naming the option and exit status 2, before anything runs (the
in-process tool's ``main``; one case as a subprocess, as users run it).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from arm_controller import arms
from arm_controller.cli.experiment import build_parser, main, plan
from arm_sim.params import ConfigError
from arm_sim.plant import PlantConfig

pytest.importorskip("pinocchio", reason="pin (Pinocchio) is not installed")

REPO = Path(__file__).resolve().parents[3]
TWO_LINK = REPO / "urdf" / "two_link.urdf"
_GOOD = TWO_LINK.read_text()
_LINK2_INERTIAL = ('<inertial>\n      <origin xyz="0.155 0 0" rpy="0 0 0"/>\n      <mass value="0.85"/>\n'
                   '      <inertia ixx="0.02042" ixy="0" ixz="0" iyy="0.02042" iyz="0" izz="0.02042"/>\n'
                   '    </inertial>')

BAD: dict[str, tuple[Callable[[str], str], str]] = {
    "prismatic": (lambda t: t.replace('name="joint2" type="revolute"', 'name="joint2" type="prismatic"'),
                  "joint 'joint2' is prismatic; only revolute joints can be simulated"),
    "floating": (lambda t: t.replace('name="joint2" type="revolute"', 'name="joint2" type="floating"'),
                 "joint 'joint2' is floating; only revolute joints can be simulated"),
    "tree": (lambda t: t.replace('<parent link="link1"/>\n    <child link="link2"/>',
                                 '<parent link="base_link"/>\n    <child link="link2"/>'),
             "joint 'joint2' branches off joint 'universe': a tree, not a serial chain"),
    "nan": (lambda t: t.replace('<mass value="0.85"/>', '<mass value="nan"/>'),
            "Could not parse inertial element for Link [link2]"),
    "no_inertia": (lambda t: t.replace(_LINK2_INERTIAL, ""),
                   "the body moved by joint 'joint2' has no mass (a link without <inertial>?)"),
    "joint_names": (lambda t: t.replace('"joint1"', '"shoulder"').replace('"joint2"', '"elbow"'),
                    "parameter 'joint_names': got ['joint1', 'joint2']; the arm"),
    "not_the_papers": (lambda t: t.replace('<mass value="0.85"/>', '<mass value="0.9"/>'),
                       "its dynamics differ from the paper's two-link model"),
}


def _experiment(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, list[str]]:
    code = main(["--engine", "inprocess", "--no-progress", "--duration", "0.01", *args])
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_arm_is_one_line_and_exit_2(case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    change, message = BAD[case]
    urdf = tmp_path / f"{case}.urdf"
    urdf.write_text(change(_GOOD))
    assert change(_GOOD) != _GOOD
    code, lines = _experiment(capsys, "--arm", str(urdf))
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("arm-experiment: ") and message in lines[0], lines[0]
    if case == "joint_names":  # the file that disagrees is named, and the URDF's names
        assert ".yaml: parameter 'joint_names'" in lines[0] and "['shoulder', 'elbow']" in lines[0], lines[0]
    else:
        assert "parameter '--arm'" in lines[0] and str(urdf) in lines[0], lines[0]


@pytest.mark.parametrize(("arm", "message"), [
    ("ur5e", "the arm has 6 joints; the plant and the control laws simulate 2-joint arms only"),
    ("panda", "got 'panda'; expected a shipped arm (three_link, two_link, ur5e) or a path to a .urdf file"),
    ("missing/arm.urdf", "missing/arm.urdf: no such file"),
    ("", "got an empty value"),
])
def test_an_arm_the_laws_cannot_run_or_that_is_not_there_is_one_line(
        arm: str, message: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, lines = _experiment(capsys, "--arm", arm)
    assert code == 2 and len(lines) == 1 and "parameter '--arm'" in lines[0] and message in lines[0], lines


def test_the_default_arm_is_the_papers_and_a_name_or_a_path_choose_it(tmp_path: Path) -> None:
    base = ["--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01"]
    (default,) = plan(build_parser().parse_args(base))
    (named,) = plan(build_parser().parse_args([*base, "--arm", "two_link"]))
    copy = tmp_path / "mine.urdf"
    copy.write_text(_GOOD)
    (given,) = plan(build_parser().parse_args([*base, "--arm", str(copy)]))
    assert default.arm == "" and Path(named.arm) == TWO_LINK.resolve()  # "": the plant's default, two_link
    assert Path(given.arm) == copy.resolve() and Path(given.arm).is_absolute()


def test_the_shipped_arms_and_what_the_laws_run() -> None:
    assert {"two_link", "ur5e"} <= set(arms.shipped())
    two_link = arms.load("two_link")
    assert two_link.joint_names == ("joint1", "joint2") and two_link.name == "two_link"
    assert two_link.description == _GOOD
    arms.check_runnable(two_link, PlantConfig())  # Table 1: the closed form the laws compute
    with pytest.raises(ConfigError, match="differ"):
        arms.check_runnable(two_link, PlantConfig(m2=0.9))  # a model.yaml that is not the URDF
    arms.check_joint_names(two_link, ("joint1", "joint2"))
    with pytest.raises(ConfigError, match="use those names, in that order"):
        arms.check_joint_names(two_link, ("joint2", "joint1"))


def test_the_plant_nodes_config_reads_a_description_or_a_file() -> None:
    assert arms.from_config(arms.ArmConfig()).source == str(arms.urdf_dir() / "two_link.urdf")
    given = arms.from_config(arms.ArmConfig(urdf="ur5e", robot_description=_GOOD))
    assert given.name == "two_link" and given.source == "URDF text"
    with pytest.raises(ConfigError, match="parameter 'robot_description'"):
        arms.from_config(arms.ArmConfig(robot_description="<robot"))


def test_as_users_run_it_a_bad_arm_is_exit_2(tmp_path: Path) -> None:
    urdf = tmp_path / "prismatic.urdf"
    urdf.write_text(BAD["prismatic"][0](_GOOD))
    done = subprocess.run([sys.executable, "-m", "arm_controller.cli.experiment", "--engine", "inprocess",
                           "--arm", str(urdf)], capture_output=True, text=True, timeout=120, check=False)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and BAD["prismatic"][1] in lines[0], done.stderr


def test_the_default_arm_honours_model_overrides_an_explicit_one_must_agree(
        capsys: pytest.CaptureFixture[str]) -> None:
    """Without --arm the arm is the paper's as model.yaml and --set configure it (as before --arm existed);
    an arm given explicitly must be the model the plant and the laws compute."""
    base = ["--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic", "--duration", "0.01",
            "--set", "plant.m1=3.0"]
    (spec,) = plan(build_parser().parse_args(base))
    assert spec.plant.m1 == 3.0 and spec.arm == ""
    code, lines = _experiment(capsys, *base[6:], "--controllers", "pid", "--arm", "two_link")
    assert code == 2 and len(lines) == 1 and "its dynamics differ" in lines[0], lines


@pytest.mark.parametrize("tool", ["arm-study", "arm-tune"])
def test_study_and_tune_take_the_same_arm_and_refuse_the_same_bad_one(
        tool: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from arm_controller.cli import study, tune

    main_of = {"arm-study": study.main, "arm-tune": tune.main}[tool]
    extra = ["--out", str(tmp_path / "out")]
    assert main_of(["--arm", "ur5e", *extra]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines[-1].startswith(f"{tool}: parameter '--arm': ") and "6 joints" in lines[-1], lines
    if tool == "arm-study":
        args = study.build_parser().parse_args(["--arm", "two_link", *extra])
        assert Path(study.settings_from(args).arm) == TWO_LINK.resolve()  # the graph cells' plant
        assert study.settings_from(study.build_parser().parse_args(extra)).arm == ""
    else:
        settings = tune.settings_from(tune.build_parser().parse_args(["--arm", "two_link", *extra]))
        assert settings.controller == "nftsmc_arbnn"


def test_the_plants_arm_is_the_models_urdf_unless_one_is_given() -> None:
    """arms.plant_arm: with model_urdf set and no arm given, the arm is that URDF, whatever its joint
    count (the graph engines' plant); an arm given must be that very URDF."""
    for urdf, joints in (("three_link.urdf", 3), ("ur5e.urdf", 6)):
        model = PlantConfig(model_urdf=urdf)
        arm = arms.plant_arm(arms.ArmConfig(), model, given=())
        assert arm.chain.n_joints == joints and Path(arm.source).name == urdf
        assert arms.plant_arm(arms.ArmConfig(urdf=urdf.removesuffix(".urdf")), model, given=("urdf",)).name == arm.name
        with pytest.raises(ConfigError, match=rf"parameter 'urdf': .*two_link.urdf: the plant and the laws compute "
                                              rf"the model's arm, model_urdf '{urdf}'"):
            arms.plant_arm(arms.ArmConfig(urdf="two_link"), model, given=("urdf",))
    assert arms.plant_arm(arms.ArmConfig(), PlantConfig(), given=()).name == "two_link"  # the paper's
