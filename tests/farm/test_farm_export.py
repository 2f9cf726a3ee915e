"""Job export: the OpenCue spec (pyoutline, no Cuebot) and the Open Job Description
template, checked and run by openjd-cli."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import yaml

from tests.conftest import run_cli
from tests.farm.conftest import TINY, VENV_BIN, run


def test_opencue_xml_names_layers_ranges_chunks_and_the_frame_by_frame_dependency(
    examples_dir, tmp_path, farm_home
):
    stage = examples_dir / "side-tail" / "shot.usda"
    xml = tmp_path / "job.xml"
    result = run_cli(
        "farm", "render", stage, "--sim", tmp_path / "sim.usdc", "-o", tmp_path / "r" / "st.####.exr",
        "--frames", "1-48x2", "--chunk", "5", "--retries", "3", "--opencue", xml, "--name", "side-tail",
    )  # fmt: skip
    assert result.code == 0, result.err
    root = ET.fromstring(xml.read_text())
    job = root.find("job")
    assert job.get("name") == "side-tail" and job.findtext("maxretries") == "3"
    layers = {layer.get("name"): layer for layer in job.find("layers")}
    assert list(layers) == ["sim", "render"]
    sim, render = layers["sim"], layers["render"]
    assert (sim.findtext("range"), sim.findtext("chunk")) == ("1-47", "47")
    assert (render.findtext("range"), render.findtext("chunk")) == ("1-47x2", "5")
    assert "--frames '#FRAME_START#-#FRAME_END#x2'" in render.findtext("cmd")
    assert render.findtext("cmd").startswith(f"celhair render {tmp_path / 'sim.shot.usda'} ")
    assert "--frames '#FRAME_START#-#FRAME_END#'" in sim.findtext("cmd")
    (depend,) = root.find("depends")
    assert depend.get("type") == "FRAME_BY_FRAME"
    assert (depend.findtext("deplayer"), depend.findtext("onlayer")) == ("render", "sim")
    assert (farm_home / ".opencue" / "sessions").is_dir()  # pyoutline's session folder, in HOME
    assert not (tmp_path / "r").exists() or not list((tmp_path / "r").glob("*.exr")), "export renders nothing"


def test_openjd_template_passes_openjd_check_and_openjd_run_renders_a_frame(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    template = tmp_path / "job.yaml"
    out = tmp_path / "r"
    result = run_cli(
        "farm", "render", stage, "-o", out / "st.####.exr", "--frames", "1-10", *TINY, "--chunk", "4",
        "--openjd", template,
    )  # fmt: skip
    assert result.code == 0, result.err
    doc = yaml.safe_load(template.read_text())
    (step,) = doc["steps"]
    (frame,) = step["parameterSpace"]["taskParameterDefinitions"]
    assert frame["type"] == "CHUNK[INT]" and frame["range"] == "1-10"
    assert frame["chunks"] == {"defaultTaskCount": 4, "rangeConstraint": "CONTIGUOUS"}

    check = run([VENV_BIN / "openjd", "check", template], timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr
    one_chunk = ["--step", "render", "--task-param", "Frame=2-2"]
    ran = run([VENV_BIN / "openjd", "run", template, *one_chunk], timeout=120)
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert sorted(p.name for p in out.glob("*.exr")) == ["st.0002.exr"]
    local = tmp_path / "local"
    assert run_cli("render", stage, "-o", local / "st.####.exr", "--frames", "2", *TINY, "-q").code == 0
    assert run_cli("diff", out / "st.0002.exr", local / "st.0002.exr").code == 0


def test_openjd_cook_gathers_after_the_cook_and_runs_strided_frames_one_task_each(examples_dir, tmp_path):
    stage = examples_dir / "side-tail" / "shot.usda"
    template = tmp_path / "cook.yaml"
    result = run_cli(
        "farm", "cook", stage, "--to", "curves", "--frames", "1-9x2", "-o", tmp_path / "c.usdc",
        "--openjd", template,
    )  # fmt: skip
    assert result.code == 0, result.err
    cook, gather = yaml.safe_load(template.read_text())["steps"]
    (frame,) = cook["parameterSpace"]["taskParameterDefinitions"]
    assert frame == {"name": "Frame", "type": "INT", "range": "1-9:2"}
    assert gather["dependencies"] == [{"dependsOn": "cook"}]
    assert gather["script"]["actions"]["onRun"]["args"][:2] == ["farm", "gather"]
    assert run([VENV_BIN / "openjd", "check", template], timeout=60).returncode == 0
