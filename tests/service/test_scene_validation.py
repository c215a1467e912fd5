"""One scene validator: the coordinator checks a submission with the renderer's own
parser and rules (snell_renderer, renderer/python/module.cpp), so every shared
bad-scene case (tests/data/bad_scenes/cases.json) is refused over HTTP with the
field path and the very message that `snell info` prints, and the same rule is
worded the same way wherever it is broken."""
import json
import subprocess
from pathlib import Path

import httpx
import pytest

from cluster import CLI_BIN, Cluster
from snell_service.core.config import Settings

BAD = Path(__file__).resolve().parents[1] / "data" / "bad_scenes"
CASES = json.loads((BAD / "cases.json").read_text())["cases"]
RENDER = {"name": "pt", "integrator": "pt", "spp": 1}
QUAD = {"quad": {"corner": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}}

pytestmark = pytest.mark.needs_built(CLI_BIN)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with Cluster(tmp_path_factory.mktemp("logs")) as c:  # the service's default limits
        yield c


def cli_error(args: list[str]) -> tuple[str, str]:
    """(field, message) of what `snell` printed for bad input, with its exit code 2."""
    run = subprocess.run([str(CLI_BIN), *args], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, run.stdout + run.stderr
    line = run.stderr.strip().splitlines()[-1].removeprefix("snell: ")
    field, sep, message = line.partition(": ")
    return (field, message) if sep and " " not in field else ("", line)


def post_raw(cluster, content: bytes) -> tuple[int, str, str]:
    r = httpx.post(f"{cluster.url}/api/v1/jobs", content=content, timeout=30,
                   headers={**cluster.headers(), "content-type": "application/json"})
    detail = r.json()["detail"]
    return r.status_code, detail["field"], detail["message"]


def scene_in_body(scene: bytes) -> bytes:
    """A job whose scene is the file's bytes as they are, inside the JSON body."""
    return b'{"renders": [' + json.dumps(RENDER).encode() + b'], "scene": ' + scene + b"}"


@pytest.mark.parametrize("case", [c for c in CASES if c["stage"] != "file"], ids=lambda c: c["file"])
def test_a_bad_scene_gets_the_same_field_and_message_over_http_as_from_the_cli(cluster, case):
    data = (BAD / case["file"]).read_bytes()
    cli_field, cli_message = cli_error(["info", str(BAD / case["file"])])
    assert cli_field == case["field"] and case.get("message_contains", "") in cli_message
    status, field, message = post_raw(cluster, scene_in_body(data))
    assert status == 422
    if case["field"] == "":  # malformed: the whole body is, at another line and column
        assert field == "" and message.startswith("malformed JSON at ")
        return
    assert (field, message) == ("scene." + cli_field, cli_message)
    # the scene as text, in a string field, is read by the same parser
    if b"\xff" not in data:  # (invalid UTF-8 cannot be put in a JSON string)
        text = {"scene": data.decode("utf-8", "surrogatepass"), "renders": [RENDER]}
        status, field, message = post_raw(cluster, json.dumps(text).encode("utf-8", "surrogatepass"))
        if case["stage"] != "json":  # (the strict pass of the body meets a lone surrogate first)
            assert (status, field, message) == (422, "scene." + cli_field, cli_message)


def test_a_corrupt_mesh_is_refused_at_submit_as_the_cli_refuses_it(cluster, tmp_path):
    """Uploaded meshes are imported at submit as a worker would (inspect_mesh)."""
    case = next(c for c in CASES if c["file"] == "corrupt_mesh_file.json")
    cli_field, cli_message = cli_error(["info", str(BAD / case["file"])])
    scene = json.loads((BAD / case["file"]).read_text())
    name = scene["shapes"][0]["mesh"]["file"]
    parts = [("job", (None, json.dumps({"scene": scene, "renders": [RENDER]}))),
             ("files", (name, (BAD / name).read_bytes()))]
    r = httpx.post(f"{cluster.url}/api/v1/jobs", files=parts, timeout=30, headers=cluster.headers())
    assert r.status_code == 422 and r.json()["detail"] == {"field": "scene." + cli_field, "message": cli_message}
    blob = httpx.post(f"{cluster.url}/api/v1/blobs", files={"file": (name, (BAD / name).read_bytes())},
                      timeout=30, headers=cluster.headers())
    assert blob.status_code == 422 and blob.json()["detail"] == {"field": "file", "message": cli_message}


def job(scene_changes: dict | None = None, **render) -> bytes:
    scene = {"camera": {"width": 16, "height": 16}, "shapes": [QUAD]}
    for part, value in (scene_changes or {}).items():
        scene[part] = {**scene.get(part, {}), **value}
    return json.dumps({"scene": scene, "renders": [{**RENDER, **render}]}).encode()


# One rule, one message, wherever it is broken: below the rule's minimum, or below
# the type's (a negative number for an unsigned field); through a field of the
# scene, of the job, or of an integrator's parameters.
WORDING = [
    ("width -5", job({"camera": {"width": -5}}), "scene.camera.width", "must be >= 1"),
    ("width 0", job({"camera": {"width": 0}}), "scene.camera.width", "must be >= 1"),
    ("width 2.5", job({"camera": {"width": 2.5}}), "scene.camera.width", "must be an integer"),
    ("width as text", job({"camera": {"width": "wide"}}), "scene.camera.width", "must be an integer"),
    ("spp -1", job(spp=-1), "renders[0].spp", "must be >= 1"),
    ("spp 0", job(spp=0), "renders[0].spp", "must be >= 1"),
    ("spp over the limit", job(spp=Settings().max_spp + 1), "renders[0].spp",
     f"must be <= {Settings().max_spp}"),
    ("spp as text", job(spp="4"), "renders[0].spp", "must be an integer"),
    ("split -1", job(params={"split": -1}), "renders[0].params.split", "must be >= 1"),
    ("split 0", job(params={"split": 0}), "renders[0].params.split", "must be >= 1"),
    ("photons over the max", job(integrator="pm", spp=None, passes=1, params={"photons_per_pass": 10**9}),
     "renders[0].params.photons_per_pass", "must be <= 100000000"),
    ("time budget 0", job(spp=None, time_budget_s=0), "renders[0].time_budget_s", "must be > 0"),
    ("tile size 2", json.dumps({**json.loads(job()), "tile_size": 2}).encode(), "tile_size", "must be >= 8"),
    ("malformed body", b'{"scene": {', "", None),
]


@pytest.mark.parametrize("name, body, field, message", WORDING, ids=[w[0] for w in WORDING])
def test_one_rule_reads_the_same_wherever_it_is_broken(cluster, name, body, field, message):
    status, got_field, got_message = post_raw(cluster, body)
    assert (status, got_field) == (422, field)
    if message is None:  # a body that is not JSON is the body's error, not the scene's
        assert got_message.startswith("malformed JSON at line 1, column 12")
    else:
        assert got_message == message


def test_the_cli_words_the_same_rules_the_same(tmp_path):
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps({"camera": {"width": -5, "height": 8}, "shapes": [QUAD]}))
    assert cli_error(["info", str(scene)]) == ("camera.width", "must be >= 1")
    scene.write_text(json.dumps({"camera": {"width": 8, "height": 8}, "shapes": [QUAD]}))
    assert cli_error(["render", str(scene), "-q", "-o", str(tmp_path / "o.exr"), "--param", "split=0"]) == (
        "params.split", "must be >= 1")
    assert cli_error(["render", str(scene), "-q", "-o", str(tmp_path / "o.exr"), "--param", "split=-1"]) == (
        "params.split", "must be >= 1")


def test_a_mesh_that_crashes_its_importer_takes_down_a_parsing_process_not_the_coordinator(cluster):
    """A 278-byte PLY (found by fuzz_mesh_ply) that made Assimp free memory twice,
    aborting the process that imported it: it declares its vertex element twice,
    which the PLY check now refuses before Assimp sees it (422 naming the problem).
    Meshes are inspected in the parsing processes still, so the next such bug in
    the importer ends a parsing process (503), not the coordinator."""
    data = (BAD / "assimp_double_free.ply").read_bytes()
    r = httpx.post(f"{cluster.url}/api/v1/blobs", files={"file": ("m.ply", data)}, timeout=60,
                   headers=cluster.headers())
    assert r.status_code == 422 and "declared twice" in r.json()["detail"]["message"], r.text
    assert cluster.coordinator.proc.alive()
    assert httpx.get(f"{cluster.url}/healthz", timeout=10).status_code == 200
    ok = httpx.post(f"{cluster.url}/api/v1/jobs", content=job(), timeout=30,
                    headers={**cluster.headers(), "content-type": "application/json"})
    assert ok.status_code == 201, ok.text
