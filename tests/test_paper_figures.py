"""`make figures` on its reduced setting: every figure written, every number within its target.

Runs ``python -m bench.paper_figures --quick`` once into a temporary folder (shorter
simulation runs, fewer public shapes) and checks what a reader of ``docs/paper.md`` relies on:
each PNG exists and is a real image of readable size, the table holds the paper's reported
numbers, and every number is finite and meets the target its row states. Skipped without
matplotlib (the ``figures`` extra).
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

pytest.importorskip("matplotlib", reason="the figures extra (matplotlib) is not installed")

ROOT = Path(__file__).resolve().parent.parent
FIGURES = (
    "fig2_quat_pdmp.png",
    "fig3_quat_vs_baseline.png",
    "fig4_mirror_cycles.png",
    "fig5_rot_pdmp.png",
    "fig6_spd_pdmp.png",
    "fig7_drilling.png",
    "fig8_sawing.png",
    "real_wheelchair.png",
)
#: every number the paper reports for these figures (METHOD of the paper, section on results)
PAPER_NUMBERS = {0.008, 0.051, 0.007, 0.047, 0.0091, 0.03, 0.006, 0.018}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_package() -> ModuleType:
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # bench/ is run from the repository root
    import bench.paper_figures as paper_figures

    return paper_figures


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    pytest.importorskip("matplotlib", reason="the figures need the 'figures' extra (matplotlib)")
    out = tmp_path_factory.mktemp("paper")
    doc = load_package().run(out, quick=True)
    return out, doc


def png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_MAGIC, f"{path.name}: not a PNG file"
    width, height = struct.unpack(">II", head[16:24])
    return int(width), int(height)


@pytest.mark.parametrize("name", FIGURES)
def test_every_figure_is_written(generated: tuple[Path, dict[str, Any]], name: str) -> None:
    out, doc = generated
    path = out / "figures" / name
    assert path.is_file(), f"{name} was not written"
    width, height = png_size(path)
    assert width >= 800 and height >= 300, f"{name}: {width} x {height} is too small to read"
    size = path.stat().st_size
    assert 20_000 < size < 300_000, f"{name}: {size} bytes (blank, or too big to commit)"
    assert name in doc["figures"]
    assert f"figures/{name}" in (out / "paper.md").read_text()


def test_every_number_is_finite_and_within_its_target(
    generated: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = generated
    rows = doc["rows"]
    assert len(rows) >= 30
    off = []
    for r in rows:
        for key in ("ours", "paper", "defaults", "target"):
            v = r[key]
            assert v is None or math.isfinite(v), f"{r['quantity']}: {key} = {v}"
        assert math.isfinite(r["ours"]), r["quantity"]
        value = r["defaults"] if r["judged"] == "defaults" else r["ours"]
        if r["target"] is None:
            continue
        met = value >= r["target"] if r["at_least"] else value <= r["target"]
        if not met:
            off.append(f"{r['figure']} {r['quantity']}: {value:.4g} vs {r['target']:.4g}")
        assert r["ok"] == met
        if r["judged"] == "defaults":  # the paper setting missed: the reason must be given
            assert "the paper setting misses the target" in r["note"]
    assert not off, "off target:\n" + "\n".join(off)


def test_the_table_holds_each_of_the_papers_numbers(
    generated: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = generated
    reported = {r["paper"] for r in doc["rows"] if r["paper"] is not None}
    assert reported >= PAPER_NUMBERS
    for r in doc["rows"]:  # each paper number is held to itself, on the same setting
        if r["paper"] is not None:
            assert r["target"] == r["paper"], r["quantity"]
            assert r["defaults"] is not None, r["quantity"]


def test_speed_against_the_peers_is_measured_in_the_same_run(
    generated: tuple[Path, dict[str, Any]],
) -> None:
    _, doc = generated
    speed = [r for r in doc["rows"] if r["figure"] == "speed"]
    names = " ".join(r["quantity"] for r in speed)
    assert "movement_primitives" in names and "pydmps" in names
    assert all(r["ours"] > 0 for r in speed)


def test_the_real_recording_is_fitted_for_each_hand(
    generated: tuple[Path, dict[str, Any]],
) -> None:
    out, doc = generated
    real = {r["quantity"]: r for r in doc["rows"] if r["figure"] == "real"}
    for side in ("R", "L"):
        period = real[f"Glove{side}: period vs median stroke duration"]
        strokes = real[f"Glove{side}: cycles kept vs strokes by peaks"]
        assert period["target"] == 0.02 and strokes["target"] == 1.0
        spread = real[f"Glove{side}: position spread (mean)"]["ours"]
        shape = real[f"Glove{side}: position shape error (mean)"]["ours"]
        assert 0.0 < spread < 100.0 and 0.0 < shape < 100.0  # mm: a hand's stroke is ~0.3 m
    md = (out / "paper.md").read_text()
    assert "## Real recordings: wheelchair propulsion" in md
    # GloveR1 misses 11 frames of 700 (1.6 %), all in short gaps: every one is filled
    assert "| R | 11 / 11 |" in md


def test_json_on_disk_is_the_returned_table(generated: tuple[Path, dict[str, Any]]) -> None:
    out, doc = generated
    on_disk = json.loads((out / "paper.json").read_text())
    assert on_disk["rows"] == doc["rows"]
    assert on_disk["quick"] is True
    md = (out / "paper.md").read_text()
    for r in doc["rows"]:
        assert r["quantity"] in md


def test_the_library_and_the_service_do_not_import_matplotlib() -> None:
    code = (
        "import sys, rpdmp, rpdmp.baselines, rpdmp.collaboration, rpdmp.impedance, app.main, "
        "app.sim.tasks; print('matplotlib' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "False"
