"""The Python reading of the proto rules against the shared bad-scene vectors
(tests/data/bad_scenes/cases.json), which the C++ validator is checked against too."""
import json
import subprocess
from pathlib import Path

import pytest

from cluster import CLI_BIN
from snell_service.errors import InputError
from snell_service.job_request import loads
from snell_service.proto import scene_pb2
from snell_service.scene_json import parse_message
from snell_service.scene_rules import apply_defaults_and_validate, describe

BAD = Path(__file__).resolve().parents[1] / "data" / "bad_scenes"
CASES = json.loads((BAD / "cases.json").read_text())["cases"]


def validate(text: str) -> scene_pb2.Scene:
    scene = parse_message(loads(text, ""), scene_pb2.Scene, "")
    apply_defaults_and_validate(scene)
    return scene


@pytest.mark.parametrize("case", [c for c in CASES if c["stage"] == "schema"], ids=lambda c: c["file"])
def test_schema_cases_are_rejected_with_the_same_field_path_as_the_renderer(case):
    with pytest.raises(InputError) as e:
        validate((BAD / case["file"]).read_text())
    assert e.value.field == case["field"]
    assert case.get("message_contains", "") in e.value.message


@pytest.mark.needs_built(CLI_BIN)
@pytest.mark.parametrize("case", [c for c in CASES if c["stage"] == "renderer"], ids=lambda c: c["file"])
def test_cross_field_cases_are_left_to_the_renderer(case):
    """The service does not copy the renderer's cross-field checks: it accepts these
    scenes (the field the case names is still there, as written), and the renderer,
    the authority, refuses each with that field: `snell info` exits 2 naming it.
    Over HTTP the worker fails the job with the same path
    (test_end_to_end.py::test_scenes_the_renderer_rejects_fail_only_their_own_jobs).
    Shown to fail: on a case entry pointing at a valid scene (cornell.json), the
    CLI exited 0."""
    path = BAD / case["file"]
    scene = validate(path.read_text())
    assert len(scene.shapes) > 0
    run = subprocess.run([str(CLI_BIN), "info", str(path)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, (run.returncode, run.stdout, run.stderr)
    assert f"{case['field']}: " in run.stderr + run.stdout, run.stderr
    assert case.get("message_contains", "") in run.stderr + run.stdout


def test_defaults_fill_present_messages_only():
    scene = validate('{"shapes": [{"sphere": {"radius": 1}, "material": {"dielectric": {}}}], "camera": {}}')
    assert scene.camera.width == 512 and list(scene.camera.up) == [0, 1, 0]
    assert scene.shapes[0].material.dielectric.ior == pytest.approx(1.5)
    assert not scene.shapes[0].HasField("emission") and not scene.shapes[0].HasField("transform")


def test_an_explicit_zero_stays_zero():
    scene = validate('{"shapes": [{"sphere": {"radius": 1}, "transform": {"rotate_deg": 0}}]}')
    assert scene.shapes[0].transform.HasField("rotate_deg") and scene.shapes[0].transform.rotate_deg == 0


def test_json_names_are_accepted_and_paths_use_proto_names():
    with pytest.raises(InputError) as e:
        validate('{"shapes": [{"sphere": {"radius": 1}}], "camera": {"fovDeg": 0}}')
    assert e.value.field == "camera.fov_deg"


def test_params_are_described_from_the_rules():
    params = {p["name"]: p for p in describe(scene_pb2.PathParams)}
    assert params["max_depth"]["default"] == 12 and params["max_depth"]["min"] == 1
    assert params["eta_scaling"]["type"] == "boolean" and params["eta_scaling"]["doc"]
