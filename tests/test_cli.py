"""The ``rpdmp`` command line: each command's output, --help, and one-line refusals (exit 2)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.mcap import read_demo, write_demo
from rpdmp import Skill
from tests.conftest import periodic_demo

COMMANDS = ["serve", "fit", "rollout", "info", "teach", "replay"]


@pytest.fixture
def demo_path(tmp_path: Path) -> Path:
    path = tmp_path / "demo.mcap"
    write_demo(periodic_demo(period=0.8, n_cycles=5), path)
    return path


@pytest.mark.parametrize("command", COMMANDS)
def test_help_for_each_command(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    assert f"usage: rpdmp {command}" in capsys.readouterr().out


def test_fit_writes_exactly_skill_to_dict_and_rollout_writes_mcap(
    demo_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = tmp_path / "model.json"
    assert main(["fit", str(demo_path), "-o", str(model), "--n-basis", "20"]) == 0
    assert re.search(r"period 0\.80\d\d s, \d cycles used", capsys.readouterr().out)
    doc = json.loads(model.read_text())
    skill = Skill.from_dict(doc)
    assert skill.to_dict() == doc and doc["params"]["n_basis"] == 20
    out = tmp_path / "out.mcap"
    assert main(["rollout", str(model), "--periods", "3", "-o", str(out)]) == 0
    rollout = read_demo(out)
    n = round(3 * skill.period_ / 0.002) + 1
    assert rollout.n_samples == n
    np.testing.assert_allclose(rollout.position, skill.rollout(n, dt=0.002)["position"])


def test_info(demo_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(demo_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_samples"] == 800 and info["topic"] == "/ee_pose"
    assert info["period_s"] == pytest.approx(0.8, rel=5e-3)
    assert info["channels"] == ["position", "orientation", "stiffness"]
    assert main(["info", str(demo_path)]) == 0
    assert "period_s" in capsys.readouterr().out


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err.strip()


def test_bad_inputs_exit_2_with_one_line(
    demo_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "missing.mcap"
    assert main(["fit", str(missing), "-o", str(tmp_path / "m.json")]) == 2
    assert one_line_error(capsys) == f"rpdmp fit: error: {missing}: no such file"
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"junk")
    assert main(["info", str(junk)]) == 2
    assert "not an MCAP file" in one_line_error(capsys)
    assert main(["rollout", str(demo_path), "-o", str(tmp_path / "x.mcap")]) == 2
    assert "not a model JSON file" in one_line_error(capsys)
    bad_model = tmp_path / "bad.json"
    bad_model.write_text('{"format": "other"}')
    assert main(["rollout", str(bad_model), "-o", str(tmp_path / "x.mcap")]) == 2
    assert "not a usable model: format: expected 'rpdmp.skill'" in one_line_error(capsys)
    assert main(["teach", "--scene", "drill", "-o", str(tmp_path / "t.mcap")]) == 2
    assert "pass --scripted" in one_line_error(capsys)
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "m.json").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["fit"],
        ["fit", "d.mcap"],
        ["rollout", "m.json", "--periods", "-1", "-o", "x.mcap"],
        ["teach", "--scene", "kitchen", "--scripted", "-o", "x.mcap"],
        ["bogus"],
    ],
)
def test_argument_errors_exit_2_with_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    assert one_line_error(capsys).startswith("rpdmp")


def test_serve_refuses_a_public_address_without_token(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("RPDMP_TOKEN", raising=False)
    assert main(["serve", "--host", "0.0.0.0"]) == 2
    assert one_line_error(capsys).startswith(
        "rpdmp serve: error: refusing to bind 0.0.0.0 without an access token: set RPDMP_TOKEN"
    )


def test_teach_fit_replay_in_the_simulator(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    demo, model, executed = tmp_path / "t.mcap", tmp_path / "m.json", tmp_path / "x.mcap"
    assert main(["teach", "--scene", "drill", "--scripted", "--periods", "2", "-o", str(demo)]) == 0
    taught = read_demo(demo)
    assert taught.source == "simulator" and "stiffness" in taught.channels
    assert main(["fit", str(demo), "-o", str(model)]) == 0
    assert (
        main(["replay", str(model), "--scene", "drill", "--periods", "1", "-o", str(executed)]) == 0
    )
    out = capsys.readouterr().out
    assert f"wrote {executed}" in out and "Max position error:" in out
    assert re.search(r"Task done: +\+[01]\.\d\d of \+1\.00 turns \((9[7-9]|100) %\)", out), out
    skill = Skill.from_dict(json.loads(model.read_text()))
    run = read_demo(executed)
    assert run.duration_s == pytest.approx(skill.period_, abs=0.01)


@pytest.fixture
def model_path(demo_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Path:
    path = tmp_path / "model.json"
    assert main(["fit", str(demo_path), "-o", str(path), "--n-basis", "15"]) == 0
    capsys.readouterr()
    return path


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["rollout", "{model}", "--periods", "100000"], "(100000 periods of 0.8"),
        (["rollout", "{model}", "--dt", "1e-9"], "at most 2,000,000"),
        (["rollout", "{model}", "--dt", "5"], "--dt: 5 s is too coarse for this model"),
        (["teach", "--scene", "drill", "--scripted", "--periods", "100000"], "--periods: "),
        (["teach", "--scene", "free", "--scripted", "--seed", "-1"], "expected an integer >= 0"),
        (["replay", "{model}", "--scene", "free", "--periods", "100000"], "--periods: "),
        (["fit", "{demo}", "--n-basis", "100000"], "n_basis: at most 2000"),
        (["fit", "{demo}", "--period", "1e9"], "longer than the recording"),
        (["fit", "{demo}", "--start", "3", "--end", "1"], "1 s is before the start (3 s)"),
        (["fit", "{demo}", "--start", "1e300"], "outside the recording"),
        (["fit", "{demo}", "--alpha-z", "1e300"], "error: "),
        (["serve", "--port", "99999"], "error: "),
        (["serve", "--viser-port", "-5"], "error: "),
        (["serve", "--data", "/proc/no/such/folder"], "--data: cannot use /proc/no/such/folder"),
    ],
)
def test_no_option_ends_in_a_traceback(
    argv: list[str],
    says: str,
    demo_path: Path,
    model_path: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out.file"
    argv = [a.format(model=model_path, demo=demo_path) for a in argv]
    if argv[0] != "serve":
        argv += ["-o", str(out)]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        code = int(exc.code or 0)
    assert code == 2
    line = one_line_error(capsys)
    assert line.startswith(f"rpdmp {argv[0]}") and says in line, line
    assert "Traceback" not in line and not out.exists()


def test_a_replay_that_did_half_its_turns_exits_1_and_says_so(
    model_path: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from app.demo import Demonstration
    from app.sim import tasks
    from tests.conftest import half_done_drill_report

    report = half_done_drill_report()
    t = np.arange(10) * 0.002
    run = Demonstration(
        t=t, position=np.zeros((10, 3)), orientation=np.tile([1.0, 0, 0, 0], (10, 1))
    )
    monkeypatch.setattr(tasks, "replay_skill", lambda *a, **k: (run, report))
    out = tmp_path / "x.mcap"
    assert main(["replay", str(model_path), "--scene", "drill", "-o", str(out)]) == 1
    captured = capsys.readouterr()
    assert re.search(r"Status: +task not done", captured.out)
    assert re.search(r"Task done: +-1\.49 of -3\.00 turns \(50 %\)", captured.out)
    assert re.search(r"All commanded turns done: +no", captured.out)
    assert (
        "the task was not done (task_not_done): the wheel turned -1.49 of the -3.00" in captured.err
    )
    assert out.exists()  # what was recorded is kept
