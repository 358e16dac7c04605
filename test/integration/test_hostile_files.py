"""Issue 16, files and caches: YAML that cannot explode, duplicate keys, a corrupt kernel cache.

ROS-free: small bags written with arm_controller.bags.write (bag_helpers); the tools are
called through their ``main`` (as in test_integrity_bags.py) or as subprocesses.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bag_helpers import write_result_bag

from arm_controller.bags import write as bagwrite
from arm_controller.bags.read import BagError
from arm_controller.bags.runinfo import load_run
from arm_controller.cli import plot as plot_cli
from arm_controller.cli import replay as replay_cli
from arm_controller.cli import score as score_cli
from arm_controller.cli.recover import main as recover_main
from arm_controller.engines.experiment import load_controller, load_plant
from arm_controller.engines.inprocess import run_inprocess
from arm_controller.paths import config_dir
from arm_controller.result import RunResult
from arm_sim import safe_yaml

REPO = Path(__file__).resolve().parents[2]

# Nine levels of nine: 9^9 (387 million) strings in some 600 bytes.
def _laughs(item: str) -> str:
    return "".join(f"{item.format(i)}&l{i} [{', '.join([f'*l{i - 1}' if i else 'lol'] * 9)}]\n" for i in range(9))


LAUGHS = _laughs("x_{}: ")


def one_line(capsys: pytest.CaptureFixture[str], code: int, prog: str, *must: str) -> str:
    out = capsys.readouterr()
    assert code == 2, out
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert lines[0].startswith(f"{prog}: "), lines[0]
    for text in must:
        assert text in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def result() -> RunResult:
    plant = load_plant(config_dir(), {"duration": 0.02, "seed": 4})
    return run_inprocess(plant, load_controller(config_dir(), "pid", {"trajectory": "periodic"}))


# -- the loader ------------------------------------------------------------------------------------


def test_loader_refuses_aliases_duplicates_and_deep_nesting_quickly() -> None:
    start = time.perf_counter()
    with pytest.raises(safe_yaml.RefusedYamlError, match=r"line 2: YAML alias \*l0 refused"):
        safe_yaml.load(LAUGHS)
    with pytest.raises(safe_yaml.RefusedYamlError, match=r"duplicate key 'kp' at lines 2 and 4"):
        safe_yaml.load("a: 1\nkp: 1\nb: 2\nkp: 3\n")
    with pytest.raises(safe_yaml.RefusedYamlError, match=r"duplicate key 'x' at lines 1 and 1"):
        safe_yaml.load("{x: 1, x: 2}")
    for deep in ("[" * 5000 + "]" * 5000, "{a: " * 5000 + "1" + "}" * 5000, "- " * 5000 + "1"):
        with pytest.raises(safe_yaml.RefusedYamlError, match="nested more than 100 deep"):
            safe_yaml.load(deep)
    assert time.perf_counter() - start < 1.0  # PyYAML alone: 12 s for 3000 nested [ (quadratic scanner)
    assert safe_yaml.load("a: 1e6\nb: -.5\nc: &x 3\nd: [1, {e: 2}]\n") == {"a": 1e6, "b": -0.5, "c": 3,
                                                                         "d": [1, {"e": 2}]}
    assert safe_yaml.load("x: {a: 1}\ny: {a: 2}\n") == {"x": {"a": 1}, "y": {"a": 2}}  # same key, two mappings


_LOADERS = {"load", "safe_load", "full_load", "unsafe_load", "load_all", "safe_load_all", "full_load_all",
            "unsafe_load_all", "compose", "compose_all", "parse", "scan"}


def test_every_yaml_read_goes_through_the_one_loader() -> None:
    offenders = []
    for path in sorted([*REPO.glob("arm_sim/**/*.py"), *REPO.glob("arm_controller/**/*.py")]):
        if path.name == "safe_yaml.py":
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("yaml", "ruamel"):
                offenders += [f"{path}:{node.lineno}: from {node.module} import ..."]
            if isinstance(node, ast.Import) and any(a.name.startswith("ruamel") for a in node.names):
                offenders += [f"{path}:{node.lineno}: import ruamel"]
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "yaml"
                    and node.attr in _LOADERS):
                offenders += [f"{path}:{node.lineno}: yaml.{node.attr}"]
    assert not offenders, "\n".join(offenders)


# -- bags ------------------------------------------------------------------------------------------


def _bomb_bag(result: RunResult, where: Path) -> Path:
    bag = write_result_bag(where / "pid-periodic", result)
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert "arm_controller.detail: ''" in text
    meta.write_text(LAUGHS + text.replace("arm_controller.detail: ''", "arm_controller.detail: *l8"))
    return bag


def test_alias_bomb_in_metadata_is_refused_by_every_bag_tool(result: RunResult, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    # Before: arm-score and arm-bag-recover ran until killed (str() of 9^9 strings).
    bag = _bomb_bag(result, tmp_path)
    words = (str(bag / "metadata.yaml"), "YAML alias *l0 refused")
    start = time.perf_counter()
    with pytest.raises(BagError, match=r"metadata.yaml: refused: line 2: YAML alias"):
        load_run(bag)
    assert time.perf_counter() - start < 1.0
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", *words)
    one_line(capsys, plot_cli.main([str(bag), "--out", str(tmp_path / "fig")]), "arm-plot", *words)
    one_line(capsys, replay_cli.main([str(bag), "--controller", "pid", "--output", str(tmp_path / "r")]),
             "arm-replay", *words)
    one_line(capsys, recover_main([str(bag), str(tmp_path / "rec")]), "arm-bag-recover", *words)
    assert not (tmp_path / "fig").exists() and not (tmp_path / "r").exists() and not (tmp_path / "rec").exists()
    assert time.perf_counter() - start < 10.0


def test_duplicate_key_in_metadata_is_refused(result: RunResult, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_result_bag(tmp_path / "pid-periodic", result)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("  ros_distro:", "  version: 8\n  ros_distro:"))
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", "duplicate key 'version' at lines")


def test_alias_bomb_in_mcap_channel_qos_is_refused(result: RunResult, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # The offered QoS profiles of each MCAP channel are YAML too (rosbag2 writes them there).
    bomb = _laughs("- ")
    original = bagwrite.CrcMcapWriter.add_connection
    monkeypatch.setattr(bagwrite.CrcMcapWriter, "add_connection",
                        lambda self, connection, _qos: original(self, connection, bomb))
    bag = write_result_bag(tmp_path / "pid-periodic", result)
    monkeypatch.undo()
    words = ("channel /joint_states: offered_qos_profiles refused: line 2: YAML alias *l0 refused",)
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", *words)
    one_line(capsys, replay_cli.main([str(bag), "--controller", "pid", "--output", str(tmp_path / "r")]),
             "arm-replay", *words)
    (bag / "metadata.yaml").unlink()  # as a killed recorder leaves it
    one_line(capsys, recover_main([str(bag), str(tmp_path / "rec")]), "arm-bag-recover", str(bag), *words)
    assert not (tmp_path / "rec").exists()


def test_alias_in_run_parameter_file_beside_a_bag_is_refused(result: RunResult, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_result_bag(tmp_path / "run" / "pid-periodic", result)
    (tmp_path / "run" / "params").mkdir()
    (tmp_path / "run" / "params" / "pid-periodic-controller.yaml").write_text(
        "controller:\n  ros__parameters: &p\n    trajectory: periodic\nother: *p\n")
    one_line(capsys, score_cli.main([str(bag)]), "arm-score", "pid-periodic-controller.yaml: refused: line 4")


# -- configuration files ---------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["duplicate", "alias"])
def test_config_files_refuse_aliases_and_duplicate_keys(case: str, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    # Before: the second kp won silently (exit 0); an alias was expanded.
    from arm_controller.cli.experiment import main as experiment_main

    config = tmp_path / "config"
    shutil.copytree(config_dir(), config)
    pid = config / "pid.yaml"
    lines = pid.read_text().splitlines()
    kp = next(i for i, line in enumerate(lines) if line.strip().startswith("kp:"))
    if case == "duplicate":
        lines.append("    kp: [1.0, 2.0]")
        must = f"pid.yaml: parameter 'kp': duplicate key 'kp' at lines {kp + 1} and {len(lines)}"
    else:
        lines[kp] = "    kp: &gains [100.0, 100.0]"
        lines.append("    kd_copy: *gains")
        must = f"pid.yaml: parameter '<file>': line {len(lines)}: YAML alias *gains refused"
    pid.write_text("\n".join(lines) + "\n")
    code = experiment_main(["--engine", "inprocess", "--controllers", "pid", "--trajectories", "periodic",
                            "--duration", "0.01", "--config-dir", str(config), "--no-progress"])
    one_line(capsys, code, "arm-experiment", must)


# -- the compiled-kernel cache ---------------------------------------------------------------------

_CACHE_NOTE = "arm_controller: compiled-kernel cache unreadable ("


def _python(code: str, cache: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900, check=False,
                          env=env, cwd=REPO)


def _notes(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(_CACHE_NOTE)]


def test_unreadable_cache_of_any_function_is_discarded_and_rebuilt(tmp_path: Path) -> None:
    # The guard is numba's, not a kernel's: a function of its own module, with garbage in its files.
    (tmp_path / "tiny_kernel.py").write_text("import numba\n\n@numba.njit(cache=True)\ndef f(x):\n    return x * 3.5\n")
    code = (f"import sys; sys.path.insert(0, {str(tmp_path)!r}); from arm_sim import compile_cache; "
            f"from pathlib import Path; compile_cache.configure(Path({str(tmp_path / 'cache')!r})); "
            "import tiny_kernel; print(tiny_kernel.f(2.0), tiny_kernel.f.stats.cache_hits)")
    first = _python(code, tmp_path / "cache")
    assert first.returncode == 0 and first.stdout.startswith("7.0 "), first.stderr
    for damage in (b"", b"\x80\x04garbage", b"\x00" * 100):
        files = sorted((tmp_path / "cache").rglob("*.nb[ci]"))
        assert {p.suffix for p in files} == {".nbi", ".nbc"}, files
        for path in files:
            path.write_bytes(damage)
        again = _python(code, tmp_path / "cache")
        assert again.returncode == 0 and again.stdout.startswith("7.0 "), again.stderr
        assert len(_notes(again.stderr)) == 1, again.stderr
        assert "tiny_kernel.f" in again.stderr and "discarded and rebuilt" in again.stderr
        rebuilt = _python(code, tmp_path / "cache")  # the rebuilt cache loads: no note, a cache hit
        assert rebuilt.returncode == 0 and not _notes(rebuilt.stderr), rebuilt.stderr
        assert rebuilt.stdout.strip().endswith("1})"), rebuilt.stdout


def test_truncated_kernel_cache_is_rebuilt_with_the_same_numbers(tmp_path: Path) -> None:
    # Before: every --engine batch run crashed with EOFError (Ran out of input) until the cache was deleted.
    code = ("from arm_controller.engines.batch import Job, run_batch; "
            "from arm_controller.engines.experiment import load_controller, load_plant; "
            "from arm_controller.paths import config_dir as d; "
            "jobs = [Job(load_plant(d(), {'duration': 0.02, 'seed': 3}), load_controller(d(), c, {})) "
            "for c in ('pid', 'nftsmc_arbnn')]; "
            "print([(o.scores, o.error) for o in run_batch(jobs)])")
    cache = tmp_path / "cache"
    first = _python(code, cache)
    assert first.returncode == 0 and "Scores" in first.stdout, first.stderr
    files = list(cache.rglob("*.nb[ci]"))
    assert any(p.name.startswith("kernels.") for p in files), files
    for path in files:
        path.write_bytes(b"")  # truncate -s0
    again = _python(code, cache)
    assert again.returncode == 0, again.stderr
    assert again.stdout == first.stdout  # the same numbers, to the last digit
    assert len(_notes(again.stderr)) == 1, again.stderr
    assert "EOFError" in _notes(again.stderr)[0]
