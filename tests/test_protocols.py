"""Protocols as plug-ins (mission.protocols): the registry, the contract's checks, the thesis's
five giving the results they gave before they moved, and a researcher's own protocol — a
file beside a mission, or an installed package's entry point — run by every command."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tokenize
from pathlib import Path

import numpy as np
import pytest

import concord
from concord.cli import main
from mission import protocols
from mission.files.missionfile import MissionError, load_mission, parse_mission
from tests.recorded import HELD_BY_UP, recorded, same

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "mission" / "examples"
NAMES = [p.stem for p in sorted(EXAMPLES.glob("*.toml"))]
FORMATION = ROOT / "examples" / "protocols"
CONCORD = [sys.executable, "-m", "concord"]


@pytest.mark.parametrize(("name", "model"), [(n, "ideal") for n in NAMES]
                         + [(n, "vehicles") for n in NAMES if n not in HELD_BY_UP])
def test_every_example_gives_the_results_it_gave_before_the_protocols_moved(capsys, name, model):
    """``concord mission simulate --json`` (``--ideal``; and the default, the vehicles' and
    the ground station's own code in one process) against its output before the thesis's
    protocols became plug-ins. ``real_time_factor`` is a measurement and ``speedup`` the pace
    (the vehicles' run says "max" since the one clock; it said 1.0), neither a result. The
    vehicles of :data:`~tests.recorded.HELD_BY_UP` are held to the same record by test_up,
    through ``concord up`` (the same code, in processes): here they would repeat a minute of it."""
    argv = ["mission", "simulate", "--json", str(EXAMPLES / f"{name}.toml")] + (["--ideal"] if model == "ideal" else [])
    assert main(argv) == 0
    new = json.loads(capsys.readouterr().out)
    old = recorded(name, model)
    for pace in ("real_time_factor", "speedup"):
        new.pop(pace, None), old.pop(pace, None)
    assert same(new, old) == []


# --- the registry ------------------------------------------------------------------------------


def test_the_registry_has_the_five_and_each_its_own_number():
    assert list(protocols.BUILT_IN) == ["sampled-first-order", "sampled-second-order", "event-triggered",
                                        "heterogeneous-lqr", "heterogeneous-ismc"]
    for name in protocols.BUILT_IN:
        cls = protocols.load(name)
        assert cls.name == name and protocols.source(cls).origin == "built in"
        assert protocols.by_id(protocols.protocol_id(name)) is cls
    assert protocols.by_id(12345) is None


def test_outside_mission_protocols_no_product_file_names_a_thesis_protocol():
    """The coordinator, the vehicles, the app and the report ask the protocol; only the
    registry (inside mission/protocols/) names one of the five."""
    names = re.compile("|".join(re.escape(n) for n in protocols.BUILT_IN))
    modules = re.compile(r"mission\.protocols\.(sampled|heterogeneous|event_triggered)")
    naming = []
    for package in ("mission", "sitl", "gcs", "concord"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if "protocols" in path.relative_to(ROOT).parts[:2] or path.name == "concord.py":
                continue  # the protocols themselves; the dialect's generated module
            with tokenize.open(path) as f:
                text = [t.string for t in tokenize.generate_tokens(f.readline) if t.type in (tokenize.STRING,
                                                                                               tokenize.NAME)]
            joined = " ".join(text)
            if names.search(joined) or modules.search(joined):
                naming.append(str(path.relative_to(ROOT)))
    assert naming == []


def test_the_contract_is_one_short_documented_module():
    source = (ROOT / "mission" / "protocols" / "base.py").read_text()
    assert len(source.splitlines()) < 200
    from mission.protocols import base

    for cls in (base.Protocol, base.SynchronousProtocol, base.AsynchronousProtocol):
        for name, member in vars(cls).items():
            if callable(member) and not name.startswith("_"):
                assert member.__doc__, f"{cls.__name__}.{name}"


def write_mission(folder: Path, protocol: str, table: str = "") -> Path:
    """The formation example's mission in ``folder``, naming ``protocol``, its table ``table``."""
    text = (FORMATION / "formation.toml").read_text()
    text = text.replace('protocol = "./formation.py:Formation"', f"protocol = {json.dumps(protocol)}")
    if table:
        text = text[: text.index("[formation]")] + table + text[text.index("[topology]"):]
    path = folder / "mission.toml"
    path.write_text(text)
    return path


PROTOCOL_HEAD = '''
from dataclasses import dataclass
from typing import ClassVar
from mission.protocols import SynchronousProtocol
from mission.protocols.parts import Motion, Tick, number
from mission.files.bounds import PERIOD
'''


@pytest.mark.parametrize("code, spec, problem", [
    ("1 / 0\n", "./p.py:P", "importing {folder}/p.py failed: ZeroDivisionError: division by zero (p.py, line 1)"),
    ("def f(:\n", "./p.py:P", "importing {folder}/p.py failed: SyntaxError"),
    ("import no_such_module_anywhere\n", "./p.py:P", "ModuleNotFoundError: No module named"),
    (PROTOCOL_HEAD + "class Q:\n    pass\n", "./p.py:P", "{folder}/p.py has no P"),
    ("P = 3\n", "./p.py:P", "is not a protocol: it is int"),
    (PROTOCOL_HEAD + "class P:\n    pass\n", "./p.py:P", "P ({folder}/p.py) is not a protocol: it is a class"),
    (PROTOCOL_HEAD + "@dataclass(frozen=True)\nclass P(SynchronousProtocol):\n    name: ClassVar[str] = 'p'\n",
     "./p.py:P", "does not meet the protocol contract: it does not implement longest_period_s, step, tick"),
    (PROTOCOL_HEAD + "class P(SynchronousProtocol):\n    name = 'Bad Name'\n    longest_period_s = 1\n"
     "    def tick(self, *a): pass\n    @classmethod\n    def step(cls, *a): pass\n",
     "./p.py:P", "its name 'Bad Name' is not lower-case words"),
    (PROTOCOL_HEAD + "@dataclass(frozen=True)\nclass P(SynchronousProtocol):\n"
     "    name: ClassVar[str] = 'event-triggered'\n"
     "    table: ClassVar[str] = 'agents'\n    h: float = 1.0\n    longest_period_s = 1\n"
     "    def tick(self, *a): pass\n    @classmethod\n    def step(cls, *a): pass\n",
     "./p.py:P", "its name 'event-triggered' is a built-in protocol's; its table 'agents' is a mission file's own "
     "key; field h is no parameter"),
    ("", "./missing.py:P", "no file {folder}/missing.py (a path is taken from the mission file's folder)"),
    ("", "gossip", "no protocol 'gossip' (built in or installed: sampled-first-order"),
    ("", "no_such_package.module:Name", "importing no_such_package.module failed: ModuleNotFoundError"),
])
def test_a_protocol_that_cannot_be_used_is_refused_naming_the_file_and_the_field(tmp_path, code, spec, problem):
    (tmp_path / "p.py").write_text(code)
    mission = write_mission(tmp_path, spec)
    with pytest.raises(MissionError) as caught:
        load_mission(mission)
    assert caught.value.field == "protocol" and caught.value.source == str(mission)
    assert problem.format(folder=tmp_path.resolve()) in caught.value.problem
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("table, field, problem", [
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1]]\n", "formation.offsets",
     "expected 4 entries, one per agent in [[agents]] order, got 3"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0]]\n", "formation.offsets[3]",
     "expected 2 numbers, got array of 1"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0, 1e9]]\n", "formation.offsets[3][1]",
     "must be within [-100, 100] m"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0, \"one\"]]\n", "formation.offsets[3][1]", "expected a number"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0, 1]]\nh_s = 0.001\n", "formation.h_s",
     "must be within [0.02, 3600] s"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0, 1]]\ncolour = 1\n", "formation.colour", "unknown field"),
    ("", "formation", "missing (protocol formation needs [formation])"),
    ("[formation]\noffsets = [[0, 0], [1, 0], [1, 1], [0, 1]]\n[sampling]\nh_s = 1\n", "sampling",
     "not used by protocol formation (it is sampled-first-order's)"),
])
def test_a_parameter_out_of_place_is_refused_by_its_field(tmp_path, table, field, problem):
    shutil.copy(FORMATION / "formation.py", tmp_path)
    mission = write_mission(tmp_path, "./formation.py:Formation", table or "\n")
    with pytest.raises(MissionError) as caught:
        load_mission(mission)
    assert caught.value.field == field and problem in caught.value.problem, str(caught.value)


def test_concord_mission_protocols_lists_each_with_its_parameters(capsys):
    assert main(["mission", "protocols", "--json"]) == 0
    listed = {p["name"]: p for p in json.loads(capsys.readouterr().out)}
    assert list(listed)[:5] == list(protocols.BUILT_IN)
    event = listed["event-triggered"]
    assert event["family"] == "asynchronous" and event["table"] == "event" and event["origin"] == "built in"
    sigma = next(p for p in event["parameters"] if p["name"] == "sigma")
    assert sigma["range"] == "(0, 1000]" and sigma["symbol"] == "σ" and sigma["required"]
    assert main(["mission", "protocols"]) == 0
    text = capsys.readouterr().out
    assert "sampled-first-order (synchronous, built in)" in text and "h_s (h): base sampling period" in text


def test_docs_list_every_built_in_protocols_parameters_as_the_code_declares_them():
    text = (ROOT / "docs" / "protocols.md").read_text()
    rows = {line.split("|")[1].strip().strip("`"): line.split("|")[2].strip()
            for line in text.splitlines() if line.startswith("| `")}
    for name in protocols.BUILT_IN:
        cls = protocols.load(name)
        for parameter, p in cls.parameters().items():
            assert rows.get(f"{cls.table}.{parameter}", "").startswith(p.bound.text()), (name, parameter)


# --- a researcher's own protocol: the formation example -------------------------------------------


DIAMOND = [[0.0, 0.8], [0.8, 0.0], [0.0, -0.8], [-0.8, 0.0]]


def formation_elsewhere(folder: Path, offsets=DIAMOND) -> Path:
    """examples/protocols/ copied into ``folder`` (outside the repository), with ``offsets``."""
    for name in ("formation.py", "formation.toml"):
        shutil.copy(FORMATION / name, folder / name)
    path = folder / "formation.toml"
    text = re.sub(r"offsets = \[\[.*\]\]", f"offsets = {json.dumps(offsets)}", path.read_text())
    path.write_text(text)
    return path


def in_shape(final: dict, offsets) -> float:
    """How far the agents are from the shape up to a common translation: max_ij ‖z_i − z_j‖, z = x − d."""
    z = np.array([final[str(i)] for i in (1, 2, 3, 4)]) - np.array(offsets)
    return float(np.linalg.norm(z[:, None] - z[None], axis=-1).max())


@pytest.mark.timeout(240)
def test_the_formation_example_copied_elsewhere_keeps_its_shape_in_simulate_and_up(tmp_path):
    """The issue's check: the example outside the repository, other offsets, run as a user
    does. Both reach the shape within 5 cm up to a translation, and the process fleet ends
    within 2 cm of the in-process one."""
    mission = formation_elsewhere(tmp_path)
    env = {**os.environ, "PYTHONPATH": ""}
    check = subprocess.run([*CONCORD, "mission", "check", mission.name], cwd=tmp_path, env=env, capture_output=True,
                           text=True, timeout=60)
    assert check.returncode == 0 and "✓ Lemma 3.1" in check.stdout, check.stderr
    ideal = json.loads(subprocess.run([*CONCORD, "mission", "simulate", "--ideal", "--json", mission.name],
                                      cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60).stdout)
    assert ideal["reached"] and ideal["protocol"] == "formation" and in_shape(ideal["final"], DIAMOND) < 1e-6
    simulated = json.loads(subprocess.run([*CONCORD, "mission", "simulate", "--json", mission.name], cwd=tmp_path,
                                          env=env, capture_output=True, text=True, timeout=120).stdout)
    assert simulated["reached"] and in_shape(simulated["final"], DIAMOND) < 0.05
    up = subprocess.run([*CONCORD, "up", mission.name, "--headless", "--speedup", "max", "--runs-dir", "runs"],
                        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert up.returncode == 0, up.stderr
    assert f"protocol formation loaded from {tmp_path.resolve() / 'formation.py'}" in up.stdout
    (folder,) = (tmp_path / "runs").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["reached"] and in_shape(summary["final"], DIAMOND) < 0.05
    for i in ("1", "2", "3", "4"):
        assert np.linalg.norm(np.subtract(summary["final"][i], simulated["final"][i])) < 0.02, i
    assert (folder / "formation.py").read_text() == (tmp_path / "formation.py").read_text()  # the run replays alone


BROKEN = """from dataclasses import dataclass
from typing import ClassVar

from formation import Formation


@dataclass(frozen=True)
class Broken(Formation):
    name: ClassVar[str] = "broken-formation"

    def tick(self, k, graph, rng, previous):
        if k == 3:
            return 1 / 0
        return super().tick(k, graph, rng, previous)
"""
BROKEN_LINE = ("protocol broken-formation failed in its own code: ZeroDivisionError: division by zero "
               "(broken.py, line 13, in tick)")


@pytest.mark.timeout(240)
def test_a_protocol_whose_code_raises_is_one_line_in_simulate_and_a_failed_run_in_up(tmp_path):
    """A researcher's bug is theirs to see in one line, not a traceback through Concord; its
    module imports the formation beside it by name, as a script would."""
    mission = formation_elsewhere(tmp_path)
    (tmp_path / "broken.py").write_text(BROKEN)
    mission.write_text(mission.read_text().replace("./formation.py:Formation", "./broken.py:Broken"))
    for extra in (["--ideal"], ["--batched"]):
        run = subprocess.run([*CONCORD, "mission", "simulate", *extra, mission.name], cwd=tmp_path,
                             capture_output=True, text=True, timeout=120)
        assert (run.returncode, run.stderr) == (1, f"concord: {BROKEN_LINE}\n"), extra
    run = subprocess.run([*CONCORD, "mission", "simulate", mission.name], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)  # the ground station's own code in the loop fails the run
    assert (run.returncode, run.stderr) == (1, f"concord: the run failed: {BROKEN_LINE}\n")
    up = subprocess.run([*CONCORD, "up", mission.name, "--headless", "--speedup", "max", "--runs-dir", "runs"],
                        cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert up.returncode == 1 and "Traceback" not in up.stderr + up.stdout, up.stderr
    assert BROKEN_LINE in up.stdout + up.stderr
    (folder,) = (tmp_path / "runs").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["state"] == "failed" and summary["error"] == BROKEN_LINE and not summary["reached"]
    assert sorted(p.name for p in folder.glob("*.py")) == ["broken.py", "formation.py"]  # all of its code


def test_a_protocol_whose_report_raises_still_leaves_the_runs_report(tmp_path, capsys):
    mission = formation_elsewhere(tmp_path)
    (tmp_path / "reporting.py").write_text(
        "from dataclasses import dataclass\nfrom typing import ClassVar\n\nfrom formation import Formation\n\n\n"
        "@dataclass(frozen=True)\nclass Reporting(Formation):\n    name: ClassVar[str] = \"reporting-formation\"\n\n"
        "    def report(self, run, summary, save):\n        return summary[\"no such key\"]\n")
    mission.write_text(mission.read_text().replace("./formation.py:Formation", "./reporting.py:Reporting"))
    assert main(["mission", "report", "--ideal", str(mission), "--out", str(tmp_path / "report")]) == 0
    text = (tmp_path / "report" / "summary.md").read_text()
    assert ("protocol reporting-formation failed in its own code: KeyError: 'no such key' (reporting.py, line 12, "
            "in report)") in text


def test_a_sweep_runs_again_what_an_edit_of_the_protocols_code_may_change(tmp_path):
    from concord.sweep.cache import run_key

    mission = formation_elsewhere(tmp_path)
    base = tmp_path / "edited_formation.py"  # a name no other test's process has imported
    (tmp_path / "formation.py").rename(base)
    (tmp_path / "broken.py").write_text(BROKEN.replace("from formation import", "from edited_formation import"))
    mission.write_text(mission.read_text().replace("./formation.py:Formation", "./broken.py:Broken"))
    key = run_key(load_mission(mission), "ideal")
    assert run_key(load_mission(mission), "ideal") == key
    base.write_text(base.read_text() + "\n# an edit\n")  # the base class's file, beside it
    assert run_key(load_mission(mission), "ideal") != key


def test_a_run_folder_of_a_formation_replays_with_its_own_copy_of_the_protocol(tmp_path):
    from gcs.replay import load_run

    mission = formation_elsewhere(tmp_path)
    code = subprocess.run([*CONCORD, "up", mission.name, "--headless", "--speedup", "max", "--runs-dir", "runs"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=180).returncode
    assert code == 0
    (folder,) = (tmp_path / "runs").iterdir()
    moved = tmp_path / "elsewhere"
    shutil.move(folder, moved)
    (tmp_path / "formation.py").unlink()  # only the run folder's copy is left
    replay = load_run(moved)
    assert replay.frames and replay.frames[-1][1].mission.protocol == "formation"


def test_a_sweep_of_the_formation_gain_draws_its_theorem_line(tmp_path):
    mission = formation_elsewhere(tmp_path)
    (tmp_path / "sweep.toml").write_text(
        f'mission = "{mission.name}"\nmodel = "ideal"\n[axes]\n'
        '"formation.beta" = {start = 0.1, stop = 1.2, num = 4}\n')
    out = subprocess.run([*CONCORD, "sweep", "sweep.toml", "--out", "swept", "--workers", "1", "--json"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    summary = json.loads((tmp_path / "swept" / "summary.json").read_text())
    (line,) = summary["boundary"]["lines"]
    assert line["theorem_bound"] == pytest.approx(0.5)  # 1 / (h max_i Σ_j a_ij) on the ring
    assert (tmp_path / "swept" / "sweep.png").stat().st_size > 0
    swept = concord.open_sweep(tmp_path / "swept")  # a sweep's table opens in pandas with one line
    assert len(swept.results) == 4 and swept.summary == summary
    assert sorted(swept.results["formation.beta"]) == pytest.approx([0.1, 0.4666667, 0.8333333, 1.2])
    with pytest.raises(MissionError, match=r"formation.beta.*must be within \(0, 1000000\] 1/s"):
        from mission.files.sweepfile import load_sweep

        (tmp_path / "bad.toml").write_text(f'mission = "{mission.name}"\nmodel = "ideal"\n[axes]\n'
                                           '"formation.beta" = [0.2, -1]\n')
        load_sweep(tmp_path / "bad.toml")


# --- an installed package's protocol ---------------------------------------------------------------


RING = '''"""A throwaway protocol package: the formation example's rule under another name."""
from dataclasses import dataclass
from typing import ClassVar

from formation import Formation


@dataclass(frozen=True)
class Ring(Formation):
    """Formation keeping on a ring, from an installed package."""

    name: ClassVar[str] = "ring-formation"
    table: ClassVar[str] = "ring"
'''


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A package registering ``ring-formation`` under the entry point, installed with pip into
    a folder of its own (on PYTHONPATH for the processes, on sys.path here)."""
    root = tmp_path_factory.mktemp("ringpkg")
    (root / "src").mkdir()
    shutil.copy(FORMATION / "formation.py", root / "src" / "formation.py")
    (root / "src" / "concord_ring.py").write_text(RING)
    (root / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools"]\nbuild-backend = "setuptools.build_meta"\n'
        '[project]\nname = "concord-ring"\nversion = "0.1"\n'
        '[project.entry-points."concord.protocols"]\n"ring-formation" = "concord_ring:Ring"\n'
        '[tool.setuptools]\npy-modules = ["concord_ring", "formation"]\npackage-dir = {"" = "src"}\n')
    target = root / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                          "--no-build-isolation", "--target", str(target), str(root)], capture_output=True, text=True,
                         timeout=240)
    assert pip.returncode == 0, pip.stderr
    sys.path.insert(0, str(target))
    yield target
    sys.path.remove(str(target))


@pytest.mark.timeout(240)
def test_an_installed_package_registers_a_protocol_that_flies(installed, tmp_path, capsys):
    assert main(["mission", "protocols"]) == 0
    text = capsys.readouterr().out
    assert "ring-formation (synchronous, concord-ring 0.1 (entry point concord.protocols: ring-formation))" in text
    table = (FORMATION / "formation.toml").read_text().split("[formation]")[1].split("[topology]")[0]
    mission = write_mission(tmp_path, "ring-formation", "[ring]" + table)
    assert load_mission(mission).protocol.name == "ring-formation"
    env = {**os.environ, "PYTHONPATH": str(installed)}
    up = subprocess.run([*CONCORD, "up", str(mission), "--headless", "--speedup", "max", "--runs-dir",
                         str(tmp_path / "runs")], env=env, capture_output=True, text=True, timeout=180)
    assert up.returncode == 0, up.stderr
    assert "protocol ring-formation loaded from concord-ring 0.1" in up.stdout
    (folder,) = (tmp_path / "runs").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    offsets = json.loads(re.search(r"offsets = (\[\[.*\]\])", table).group(1))
    assert summary["reached"] and summary["protocol"] == "ring-formation" and in_shape(summary["final"], offsets) < 0.05


def test_a_protocol_pickles_as_where_it_loads_from(tmp_path):
    """A sweep's worker loads the mission's protocol again from its spec, even a file's."""
    import pickle

    mission = load_mission(formation_elsewhere(tmp_path))
    again = pickle.loads(pickle.dumps(mission))
    assert again == mission and type(again.protocol) is type(mission.protocol)
    blob = pickle.dumps(mission.protocol)
    assert str(tmp_path.resolve() / "formation.py").encode() in blob


def test_a_vehicle_refuses_a_protocol_it_cannot_load(tmp_path):
    out = subprocess.run([*CONCORD, "sitl", "rover", "--protocol", f"{tmp_path}/none.py:X"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and out.stdout == ""
    assert f"--protocol: {tmp_path}/none.py:X: no file {tmp_path}/none.py" in out.stderr


def test_a_bad_table_does_not_depend_on_the_mission_read_as_data(tmp_path):
    """parse_mission of the same text gives the same protocol: it reads no file twice."""
    mission = formation_elsewhere(tmp_path)
    a = load_mission(mission)
    b = parse_mission(mission.read_text(), str(mission))
    assert a == b
