"""The HTTP API on a real coordinator and redis-server: bad input gets its 4xx with
the field path; the read endpoints have the documented shapes. No renderer needed."""
import hashlib
import json
import re
import subprocess
import time
from html.parser import HTMLParser
from pathlib import PurePosixPath

import grpc
import httpx

from snell_service.schemas import JobCreate
import pytest
from cluster import REPO, SCENES, VENV_BIN, Cluster, child_env, exr_from_bytes, metric_families, wait_until
from queue_client import QueueClient

UPLOAD_LIMIT = 1024 * 1024
OFFLOAD_BYTES = 16 * 1024  # bodies above are parsed in the coordinator's parsing processes
QUAD = {"quad": {"corner": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}}
SCENE = {"camera": {"width": 64, "height": 48}, "shapes": [QUAD]}
TRIANGLE_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def body(scene=None, **render) -> dict:
    r = {k: v for k, v in {"name": "pt", "integrator": "pt", "spp": 4, **render}.items() if v is not None}
    return {"scene": SCENE if scene is None else scene, "renders": [r], "tile_size": 32}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    # The coordinator serves the repository's own web/ (its default web_dir), not a stub.
    with Cluster(tmp_path_factory.mktemp("logs"), lease_timeout_s=1.0, max_width=256, max_height=256,
                 max_pixels=128 * 128, max_upload_bytes=UPLOAD_LIMIT, max_spp=4096,
                 offload_bytes=OFFLOAD_BYTES) as c:
        yield c


def post(cluster, payload=None, who="alice", **kw) -> httpx.Response:
    kw["headers"] = {**cluster.headers(who), **kw.get("headers", {})}
    return httpx.post(f"{cluster.url}/api/v1/jobs", timeout=30, **({"json": payload} if payload is not None else {}),
                      **kw)


def get(cluster, path: str, who="alice", headers: dict | None = None, **kw) -> httpx.Response:
    return httpx.get(f"{cluster.url}{path}", timeout=30, headers={**cluster.headers(who), **(headers or {})}, **kw)


def error_of(r: httpx.Response) -> tuple[int, str]:
    detail = r.json()["detail"]
    assert set(detail) == {"field", "message"} and detail["message"]
    return r.status_code, detail["field"]


def with_scene(**changes) -> dict:
    scene = json.loads(json.dumps(SCENE))
    scene.update(changes)
    return scene


BAD_JSON = [
    ("malformed body", dict(content=b'{"scene": {', headers={"content-type": "application/json"}), ""),
    ("scene text malformed", {"json": {"scene": '{"shapes": [', "renders": body()["renders"]}}, "scene"),
    ("NaN token", dict(content=b'{"scene": {"shapes": [{"sphere": {"radius": NaN}}]}, "renders": '
                       b'[{"name": "a", "integrator": "pt", "spp": 1}]}', headers={"content-type": "application/json"}),
     "scene.shapes[0].sphere.radius"),
]


@pytest.mark.parametrize("name, kw, field", BAD_JSON, ids=[c[0] for c in BAD_JSON])
def test_malformed_json_is_422_at_its_document(cluster, name, kw, field):
    r = post(cluster, **kw) if "content" in kw else post(cluster, kw["json"])
    assert error_of(r) == (422, field)


CASES = [
    ("unknown scene field", body(with_scene(shapes=[{**QUAD, "material": {"dielectric": {"bogus": 1}}}])),
     "scene.shapes[0].material.dielectric.bogus"),
    ("unknown body field", {**body(), "bogus": 1}, "bogus"),
    ("negative ior", body(with_scene(shapes=[{**QUAD, "material": {"dielectric": {"ior": -1}}}])),
     "scene.shapes[0].material.dielectric.ior"),
    ("Infinity string", body(with_scene(shapes=[{**QUAD, "emission": {"radiance": [1, "Infinity", 1]}}])),
     "scene.shapes[0].emission.radiance[1]"),
    ("negative width", body(with_scene(camera={"width": -5})), "scene.camera.width"),
    ("width over the service limit", body(with_scene(camera={"width": 300, "height": 10})), "scene.camera.width"),
    ("pixels over the service limit", body(with_scene(camera={"width": 256, "height": 256})), "scene.camera.width"),
    ("no shapes", body({"camera": {"width": 8, "height": 8}}), "scene.shapes"),
    ("spp 0", body(spp=0), "renders[0].spp"),
    ("spp negative", body(spp=-3), "renders[0].spp"),
    ("spp as text", body(spp="16"), "renders[0].spp"),
    ("spp over the service limit", body(spp=10**6), "renders[0].spp"),
    ("unknown integrator", body(integrator="bdpt"), "renders[0].integrator"),
    ("pm counts passes", body(integrator="pm"), "renders[0].spp"),
    ("two budgets", body(passes=3), "renders[0]"),
    ("no budget", body(spp=None), "renders[0]"),
    ("unknown param", body(params={"max_depht": 3}), "renders[0].params.max_depht"),
    ("param out of range", body(params={"split": 0}), "renders[0].params.split"),
    ("param of the wrong type", body(params={"eta_scaling": "yes"}), "renders[0].params.eta_scaling"),
    ("bad time budget", body(spp=None, time_budget_s=-1), "renders[0].time_budget_s"),
    ("target error NaN", body(spp=None, target_rel_error=float("nan")), "renders[0].target_rel_error"),
    ("unknown preset", body(spp=None, preset="best"), "renders[0].preset"),
    ("bad render name", body(name="a/b"), "renders[0].name"),
    ("no renders", {"scene": SCENE, "renders": []}, "renders"),
    ("tile too small", {**body(), "tile_size": 2}, "tile_size"),
    ("negative seed", {**body(), "seed": -1}, "seed"),
    ("mesh file without upload", body(with_scene(shapes=[{"mesh": {"file": "/etc/passwd.obj"}}])),
     "scene.shapes[0].mesh.file"),
    ("unknown blob", body(with_scene(shapes=[{"mesh": {"blob": "0" * 64}}])), "scene.shapes[0].mesh.blob"),
    ("blob not a hash", body(with_scene(shapes=[{"mesh": {"blob": "../x"}}])), "scene.shapes[0].mesh.blob"),
]


@pytest.mark.parametrize("name, payload, field", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_422_with_the_field_path(cluster, name, payload, field):
    if name == "target error NaN":
        r = post(cluster, content=json.dumps(payload).encode(), headers={"content-type": "application/json"})
    else:
        r = post(cluster, payload)
    assert error_of(r) == (422, field)


def test_duplicate_render_names_are_rejected(cluster):
    payload = body()
    payload["renders"].append(dict(payload["renders"][0]))
    assert error_of(post(cluster, payload)) == (422, "renders[1].name")


def test_an_upload_over_the_limit_is_413(cluster):
    big = b"v 0 0 0\n" * (UPLOAD_LIMIT // 8 + 1)
    job = json.dumps(body(with_scene(shapes=[{"mesh": {"file": "big.obj"}}])))
    r = post(cluster, files=[("job", (None, job)), ("files", ("big.obj", big))])
    assert error_of(r) == (413, "upload")
    assert error_of(httpx.post(f"{cluster.url}/api/v1/blobs", content=big, headers=cluster.headers())) == (413, "upload")


def test_multipart_uploads_meshes_by_content_hash(cluster):
    scene = with_scene(shapes=[{"mesh": {"file": "tri.obj"}}])
    r = post(cluster, files=[("job", (None, json.dumps(body(scene)))), ("files", ("tri.obj", TRIANGLE_OBJ))])
    assert r.status_code == 201, r.text
    sha = hashlib.sha256(TRIANGLE_OBJ).hexdigest()
    assert get(cluster, f"/api/v1/blobs/{sha}").content == TRIANGLE_OBJ
    # the stored content can be named by hash afterwards, without uploading again
    again = post(cluster, body(with_scene(shapes=[{"mesh": {"blob": sha, "file": "tri.obj"}}])))
    assert again.status_code == 201, again.text


def test_multipart_errors_name_the_part(cluster):
    scene = with_scene(shapes=[{"mesh": {"file": "tri.obj"}}])
    stray = post(cluster, files=[("job", (None, json.dumps(body(scene)))), ("files", ("tri.obj", TRIANGLE_OBJ)),
                                 ("files", ("other.obj", TRIANGLE_OBJ))])
    assert error_of(stray) == (422, "upload")
    assert error_of(post(cluster, files=[("files", ("tri.obj", TRIANGLE_OBJ))])) == (422, "job")


def test_blob_upload_answers_the_hash(cluster):
    r = httpx.post(f"{cluster.url}/api/v1/blobs", content=TRIANGLE_OBJ, headers=cluster.headers())
    assert r.status_code == 201 and r.json() == {"sha256": hashlib.sha256(TRIANGLE_OBJ).hexdigest(),
                                                 "size": len(TRIANGLE_OBJ)}
    assert httpx.head(f"{cluster.url}/api/v1/blobs/{r.json()['sha256']}", headers=cluster.headers()).status_code == 200
    assert error_of(get(cluster, f"/api/v1/blobs/{'1' * 64}")) == (404, "sha256")


def test_unknown_jobs_and_renders_are_404(cluster):
    assert error_of(get(cluster, "/api/v1/jobs/abc123")) == (404, "job_id")
    job = post(cluster, body()).json()
    assert error_of(get(cluster, f"/api/v1/jobs/{job['id']}/renders/nope.exr")) == (404, "name")
    assert error_of(get(cluster, f"/api/v1/jobs/{job['id']}/renders/pt/tiles/99.exr")) == (404, "index")


def test_a_job_shows_its_renders_with_defaults_filled(cluster):
    r = post(cluster, {"scene": SCENE, "renders": [{"name": "d", "integrator": "pt", "preset": "draft"},
                                                   {"name": "p", "integrator": "pm", "passes": 3,
                                                    "params": {"photons_per_pass": 1000}}]})
    assert r.status_code == 201, r.text
    job = r.json()
    # The default tile is 64 pixels (the benchmark's service-overhead measurement): one tile here.
    assert (job["status"], job["width"], job["height"], job["tiles_x"], job["tiles_y"]) == ("queued", 64, 48, 1, 1)
    draft, pm = job["renders"]
    # The draft preset for pt is 8 spp at max_depth 8: the table in presets.py's
    # docstring, from the measurement in tests/bench/results/summary.md (written
    # here, not imported, so that a changed preset fails this test).
    assert draft["budget"] == {"spp": 8} and draft["params"]["max_depth"] == 8
    assert draft["params"]["split"] == 4 and draft["params"]["rr_depth"] == 8  # proto defaults fill the rest
    assert pm["budget"] == {"passes": 3} and pm["passes_total"] == 3 and pm["params"]["photons_per_pass"] == 1000
    assert pm["params"]["alpha"] == pytest.approx(0.6667)
    assert job["id"] in [j["id"] for j in get(cluster, "/api/v1/jobs").json()["jobs"]]


def test_open_ended_renders_have_no_pass_total(cluster):
    job = post(cluster, body(spp=None, time_budget_s=2.5)).json()
    assert job["renders"][0]["passes_total"] is None and job["renders"][0]["budget"] == {"time_budget_s": 2.5}


def test_events_images_and_history_follow_the_render(make_cluster):
    cluster = make_cluster()  # its own queue: nothing of the other tests in it
    job = post(cluster, body(spp=7)).json()
    worker = QueueClient(cluster.coordinator.grpc_address, "py-events", token=cluster.tokens["worker"])
    task = worker.lease()
    assert worker.report(task, 0.5).accepted
    partial = exr_from_bytes(get(cluster, f"/api/v1/jobs/{job['id']}/renders/pt.exr").content,
                             cluster.log_dir)
    assert partial["samples"].max() == 1 and partial["samples"].min() == 0  # available mid-render
    worker.drain(0.5)
    worker.close()
    events = read_events(cluster, job["id"])
    tiles = [e for e in events if e["event"] == "tile"]
    assert len(tiles) == 4 * 3 and events[-1]["event"] == "end" and events[-1]["data"]["status"] == "done"
    assert set(tiles[0]["data"]) == {"render", "index", "x", "y", "width", "height", "pass", "samples",
                                     "elapsed_s", "rel_error"}
    assert any(e["event"] == "status" for e in events)
    resumed = read_events(cluster, job["id"], last_event_id=tiles[5]["id"])
    assert [e["id"] for e in resumed] == [e["id"] for e in events[events.index(tiles[5]) + 1:]]
    tile = exr_from_bytes(get(cluster, f"/api/v1/jobs/{job['id']}/renders/pt/tiles/3.exr").content,
                          cluster.log_dir)
    assert (tile["x"], tile["y"], tile["full_width"], tile["full_height"]) == (32, 32, 64, 48)
    assert tile["rgb"].shape == (16, 32, 3) and set(tile["samples"].ravel()) == {7.0}
    points = get(cluster, f"/api/v1/jobs/{job['id']}/renders/pt/history").json()["points"]
    assert [p["samples"] for p in points] == [1, 3, 7] and points[0]["rel_error"] is None


def read_events(cluster, job_id: str, last_event_id: str | None = None) -> list[dict]:
    headers = {"Last-Event-ID": last_event_id} if last_event_id else {}
    events, current = [], {}
    headers.update(cluster.headers())
    with httpx.stream("GET", f"{cluster.url}/api/v1/jobs/{job_id}/events", headers=headers, timeout=30) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith(":"):
                continue
            if not line:
                if "event" in current:
                    events.append(current)
                    if current["event"] == "end":
                        break
                current = {}
                continue
            key, _, value = line.partition(": ")
            current[key] = json.loads(value) if key == "data" else value
    return events


def test_workers_params_examples_health_metrics(cluster):
    QueueClient(cluster.coordinator.grpc_address, "py-listed", token=cluster.tokens["worker"]).lease(wait_ms=50)
    workers = get(cluster, "/api/v1/workers", who="admin").json()["workers"]
    assert {"worker_id", "host", "threads", "last_heartbeat_s_ago", "tiles_done", "samples_per_s", "state"} <= set(
        workers[0]) and "py-listed" in [w["worker_id"] for w in workers]
    params = get(cluster, "/api/v1/params").json()
    assert [i["name"] for i in params["integrators"]] == ["pt", "pm"] and set(params["presets"]) == {
        "draft", "preview", "final"}
    # The measured presets (presets.py's table; tests/bench/results/summary.md), written out here.
    assert {name: {i: p["budget"] for i, p in v.items()} for name, v in params["presets"].items()} == {
        "draft": {"pt": {"spp": 8}, "pm": {"passes": 1}}, "preview": {"pt": {"spp": 64}, "pm": {"passes": 8}},
        "final": {"pt": {"spp": 256}, "pm": {"passes": 64}}}
    names = [s["name"] for s in get(cluster, "/api/v1/scenes/examples").json()["scenes"]]
    assert "cornell" in names
    assert "shapes" in get(cluster, "/api/v1/scenes/examples/cornell").json()
    glass = get(cluster, "/api/v1/scenes/examples/glass").json()
    meshes = [s["mesh"] for s in glass["shapes"] if "mesh" in s]
    assert meshes and all(len(m["blob"]) == 64 for m in meshes)  # ready to submit as it is
    glass["camera"].update(width=16, height=16)
    assert post(cluster, body(glass)).status_code == 201
    assert httpx.get(f"{cluster.url}/healthz").json()["status"] == "ok"


# --- /api/v1/params against scene.proto, read as text ---------------------------------------

def proto_rules(text: str) -> dict[str, dict[str, dict]]:
    """scene.proto's `(rule)` options per field of each *Params message, read from the
    .proto text with a regex (not through the generated descriptors the coordinator
    reads): message -> field -> {type, default, min, gt, max}."""
    out = {}
    for message, body in re.findall(r"message (\w+Params) \{(.*?)\n\}", text, re.S):
        fields = {}
        for ftype, name, rule in re.findall(r"optional (\w+) (\w+) = \d+ \[\(rule\) = \{(.*?)\}\];", body, re.S):
            r = {"type": ftype, "default": json.loads(re.search(r'default_value: "([^"]*)"', rule)[1])}
            for bound in ("min", "gt", "max"):
                m = re.search(rf"\b{bound}: ([-+0-9.e]+)", rule)
                r[bound] = float(m[1]) if m else None
            fields[name] = r
        out[message] = fields
    return out


def test_params_serves_scene_protos_defaults_and_bounds(cluster):
    """Shown to fail: with describe() in scene_rules.py serving a `gt` bound as `min`,
    pm's alpha (gt: 0) fails on its min."""
    proto = (REPO / "proto" / "scene.proto").read_text()
    rules = proto_rules(proto)
    # Which message holds each integrator's parameters: the `oneof` of IntegratorParams.
    integrator_of = dict(re.findall(r"(\w+Params) (pt|pm) = \d+\b", proto))
    assert sorted(integrator_of.values()) == ["pm", "pt"] and all(rules[m] for m in integrator_of)
    served = {i["name"]: {p["name"]: p for p in i["params"]} for i in get(cluster, "/api/v1/params").json()[
        "integrators"]}
    json_type = {"uint32": "integer", "float": "number", "double": "number", "bool": "boolean"}
    for message, integrator in integrator_of.items():
        assert set(served[integrator]) == set(rules[message]), integrator
        for name, rule in rules[message].items():
            p = served[integrator][name]
            assert p["type"] == json_type[rule["type"]], (integrator, name)
            assert p["default"] == pytest.approx(rule["default"]), (integrator, name)
            for bound in ("min", "gt", "max"):
                assert p.get(bound) == (None if rule[bound] is None else pytest.approx(rule[bound])), (
                    integrator, name, bound)
    # A spot check of the regex reading itself: the README's defaults.
    assert rules["PathParams"]["max_depth"]["default"] == 12 and rules["PhotonParams"]["alpha"]["default"] == 0.6667


# --- /metrics, parsed as Prometheus text, against counts this test makes --------------------

def test_metrics_count_what_the_queue_did(make_cluster):
    """A sequence of queue calls whose every count is known: 4 tasks queued, a lease
    committed, one left to lapse and reclaimed, its late report, a forged lease,
    a cancelled job. Each counter and gauge must show exactly that. Shown to fail:
    with the `jobs` label values unquoted in queue/metrics.py the parser refuses the
    text (ValueError: Invalid labels), and with lua.py's tasks_reclaimed HINCRBY
    removed, tasks_reclaimed_total is 0 where 1 is due."""
    cluster = make_cluster(lease_timeout_s=0.5, heartbeat_ms=100)
    job = post(cluster, body(spp=1)).json()  # 64x48 in 32-pixel tiles: 4 tasks, one pass
    a = QueueClient(cluster.coordinator.grpc_address, "metrics-a", token=cluster.tokens["worker"])
    b = QueueClient(cluster.coordinator.grpc_address, "metrics-b", token=cluster.tokens["worker"])
    assert a.report(a.lease()).accepted
    lapsed = a.lease()
    time.sleep(0.5 + 0.3)  # past the lease timeout, never heartbeated
    reclaimed = b.lease()
    assert reclaimed.attempt == 2 and not a.report(lapsed).accepted
    forged = b.result(reclaimed)
    forged.lease_id = reclaimed.lease_id.rsplit(".", 1)[0] + "." + "0" * 32  # the right task, a guessed secret
    with pytest.raises(grpc.RpcError) as denied:
        b.report(reclaimed, result=forged)
    assert denied.value.code() == grpc.StatusCode.PERMISSION_DENIED
    assert b.report(reclaimed).accepted

    values, types = metric_families(get(cluster, "/metrics", who="admin").text)
    assert {k: values[f"snell_{k}"] for k in ("tasks_queued", "tasks_leased", "tasks_enqueued_total",
                                               "tasks_leased_total", "tasks_done_total", "tasks_reclaimed_total",
                                               "results_stale_dropped_total", "requests_denied_total",
                                               "tasks_dropped_total")} == {
        "tasks_queued": 2, "tasks_leased": 0, "tasks_enqueued_total": 4, "tasks_leased_total": 3,
        "tasks_done_total": 2, "tasks_reclaimed_total": 1, "results_stale_dropped_total": 1,
        "requests_denied_total": 1, "tasks_dropped_total": 0}
    assert values['snell_jobs{status="running"}'] == 1 and sum(
        v for k, v in values.items() if k.startswith("snell_jobs{")) == 1
    assert sum(v for k, v in values.items() if k.startswith("snell_workers{")) == 2
    assert types["snell_tasks_done"] == "counter" and types["snell_tasks_queued"] == "gauge"

    b.drain()
    assert cluster.wait_job(job["id"], 30)["status"] == "done"
    cancelled = post(cluster, body(spp=1)).json()
    assert httpx.delete(f"{cluster.url}/api/v1/jobs/{cancelled['id']}", headers=cluster.headers(),
                        timeout=30).status_code == 200
    values, _ = metric_families(get(cluster, "/metrics", who="admin").text)
    assert (values["snell_tasks_done_total"], values["snell_tasks_enqueued_total"], values["snell_tasks_queued"],
            values["snell_tasks_dropped_total"]) == (4, 8, 0, 4)
    assert (values['snell_jobs{status="done"}'], values['snell_jobs{status="cancelled"}'],
            values['snell_jobs{status="running"}'], values['snell_jobs{status="queued"}']) == (1, 1, 0, 0)
    # Committed in the last 60 s, in whole 10 s buckets before the current one: at most the 4 tiles.
    assert 0 <= values["snell_tiles_per_second"] <= 4 / 60
    a.close()
    b.close()


# --- the viewer: the repository's web/, every file it loads -----------------------------------

class Assets(HTMLParser):
    """The scripts and stylesheets a page loads."""

    def __init__(self):
        super().__init__()
        self.paths: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script" and a.get("src"):
            self.paths.append(a["src"])
        if tag == "link" and a.get("rel") == "stylesheet":
            self.paths.append(a["href"])


IMPORT = re.compile(r"""(?:^|\n)\s*(?:import|export)\b[^;'"]*?(?:from\s*)?['"]([^'"]+\.m?js)['"]""")


def test_the_viewer_is_served_beside_the_api(cluster):
    """GET / is web/index.html itself, and every script, stylesheet and module it
    loads (following static imports from js/ui/main.js) is served byte for byte
    from web/ with the viewer's Content-Security-Policy. Shown to fail against the
    stub index.html this module used to serve (its bytes differ from web/'s)."""
    web = REPO / "web"
    page = httpx.get(f"{cluster.url}/")
    assert page.status_code == 200 and page.content == (web / "index.html").read_bytes()
    assert "script-src 'self'" in page.headers["content-security-policy"]
    parser = Assets()
    parser.feed(page.text)
    todo, served = list(parser.paths), set()
    assert "js/ui/main.js" in todo
    while todo:
        path = str(PurePosixPath(todo.pop()))
        if path in served:
            continue
        r = httpx.get(f"{cluster.url}/{path}")
        assert r.status_code == 200 and r.content == (web / path).read_bytes(), path
        served.add(path)
        if path.endswith(".js"):
            base = PurePosixPath(path).parent
            todo += [_normal(base / spec) for spec in IMPORT.findall(r.text) if spec.startswith(".")]
    assert len(served) > 20, served  # the viewer's modules, not one stub page
    spec = httpx.get(f"{cluster.url}/openapi.json").json()
    assert "JobCreate" in spec["components"]["schemas"] and "/api/v1/jobs/{job_id}/events" in spec["paths"]
    assert set(spec["paths"]["/api/v1/jobs"]["post"]["requestBody"]["content"]) == {
        "application/json", "multipart/form-data"}


def _normal(p: PurePosixPath) -> str:
    parts = []
    for part in p.parts:
        if part == "..":
            parts.pop()
        elif part != ".":
            parts.append(part)
    return "/".join(parts)


def test_healthz_says_when_the_parsing_processes_have_started(make_cluster):
    """ "parsers" goes from "starting" to "ready" once both pool processes have done
    their imports; each is then a child of the coordinator that no longer runs."""
    c = make_cluster()
    states = set()
    def ready():
        states.add(httpx.get(f"{c.url}/healthz", timeout=5).json()["parsers"])
        return "ready" in states
    wait_until(ready, 60, "the parsing processes to start")
    assert states <= {"starting", "ready"}
    children = [int(p) for p in open(f"/proc/{c.coordinator.proc.pid}/task/{c.coordinator.proc.pid}/children").read().split()]
    python = [p for p in children if "python" in open(f"/proc/{p}/comm").read()]
    assert len(python) >= 2, children  # parse_processes = 2, the default
    cpu = lambda p: sum(int(x) for x in open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[11:13])
    before = [cpu(p) for p in python]
    time.sleep(0.5)
    assert [cpu(p) for p in python] == before  # idle: their start-up was over when "ready" was said


def test_healthz_fails_without_redis(make_cluster):
    c = make_cluster()
    c.redis.stop()
    assert httpx.get(f"{c.url}/healthz", timeout=10).status_code == 503


# --- bad input, completed: nesting, surrogates, Last-Event-ID, empty meshes --------------

DEEP = 1000


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def test_nesting_is_bounded_before_parsing(cluster):
    """The renderer's strict pass (snell_renderer.check_json) stops at the scene's depth
    bound, 32, wherever the nesting is, and names where it went too deep."""
    deep_at = "[0]" * 32
    r = post(cluster, content=f'{{"scene": {nested(DEEP)}}}'.encode(), headers={"content-type": "application/json"})
    assert error_of(r) == (422, "scene" + deep_at) and "nested deeper than 32 levels" in r.json()["detail"]["message"]
    in_params = json.dumps(body(params={"split": 1})).replace('"split": 1', f'"split": {nested(DEEP)}')
    r = post(cluster, content=in_params.encode(), headers={"content-type": "application/json"})
    assert error_of(r) == (422, "renders[0].params.split" + "[0]" * 29)
    r = post(cluster, files=[("job", (None, f'{{"renders": {nested(DEEP)}}}'))])
    assert error_of(r) == (422, "renders" + deep_at) and "nested deeper" in r.json()["detail"]["message"]
    as_text = {"scene": nested(DEEP), "renders": body()["renders"]}
    assert error_of(post(cluster, as_text)) == (422, "scene[0]")  # a scene holds no array in an array
    # brackets inside strings are not nesting
    ok = body(with_scene(shapes=[{"mesh": {"file": "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[.obj"}}]))
    assert error_of(post(cluster, ok)) == (422, "scene.shapes[0].mesh.file")  # not uploaded: but parsed


def test_a_lone_surrogate_is_422_naming_its_field(cluster):
    text = json.dumps(body(name="SURR")).replace("SURR", "\\ud800")
    r = post(cluster, content=text.encode(), headers={"content-type": "application/json"})
    assert error_of(r) == (422, "renders[0].name")
    key = '{"scene": {"\\udfff": 1}, "renders": []}'
    r = post(cluster, content=key.encode(), headers={"content-type": "application/json"})
    assert error_of(r) == (422, "scene") and r.json()["detail"]["message"].startswith("a key is an invalid string")
    # a pair is a character, and fine
    pair = json.dumps(body(with_scene(shapes=[{"mesh": {"file": "PAIR.obj"}}]))).replace("PAIR", "\\ud83d\\ude00")
    r = post(cluster, content=pair.encode(), headers={"content-type": "application/json"})
    assert error_of(r) == (422, "scene.shapes[0].mesh.file") and "\U0001F600" in r.json()["detail"]["message"]


@pytest.mark.parametrize("value", ["garbage", "1-2-3", "-1-0", "18446744073709551616-0", "1-"])
def test_a_bad_last_event_id_is_400(cluster, value):
    job = post(cluster, body()).json()
    r = get(cluster, f"/api/v1/jobs/{job['id']}/events", headers={"Last-Event-ID": value})
    assert error_of(r) == (400, "Last-Event-ID")


def test_an_empty_uploaded_mesh_is_422_at_submit(cluster):
    scene = with_scene(shapes=[{"mesh": {"file": "empty.obj"}}])
    r = post(cluster, files=[("job", (None, json.dumps(body(scene)))), ("files", ("empty.obj", b""))])
    assert error_of(r) == (422, "scene.shapes[0].mesh.file") and "empty" in r.json()["detail"]["message"]
    r = httpx.post(f"{cluster.url}/api/v1/blobs", content=b"", headers=cluster.headers())
    assert error_of(r) == (422, "file")


# --- uploads matched to the scene's relative mesh paths ----------------------------------

def glass_job() -> dict:
    scene = json.loads((SCENES / "glass.json").read_text())
    scene["camera"].update(width=32, height=32)
    return body(scene)


GLASS_OBJ = (SCENES / "meshes" / "glass_blob.obj").read_bytes() if (SCENES / "meshes").exists() else b""


@pytest.mark.parametrize("name", ["glass_blob.obj", "meshes/glass_blob.obj", "glass/meshes/glass_blob.obj",
                                  "meshes\\glass_blob.obj"])
def test_glass_is_accepted_with_its_mesh_by_name_or_folder_path(cluster, name):
    r = post(cluster, files=[("job", (None, json.dumps(glass_job()))), ("files", (name, GLASS_OBJ))])
    assert r.status_code == 201, r.text


def test_an_ambiguous_upload_name_is_422_naming_the_mesh(cluster):
    two = [("files", ("a/glass_blob.obj", GLASS_OBJ)), ("files", ("b/glass_blob.obj", GLASS_OBJ))]
    r = post(cluster, files=[("job", (None, json.dumps(glass_job())))] + two)
    assert error_of(r) == (422, "scene.shapes[2].mesh.file") and "a/glass_blob.obj" in r.json()["detail"]["message"]
    # one bare name for two different files of the same name
    scene = with_scene(shapes=[{"mesh": {"file": "a/tri.obj"}}, {"mesh": {"file": "b/tri.obj"}}])
    r = post(cluster, files=[("job", (None, json.dumps(body(scene)))), ("files", ("tri.obj", TRIANGLE_OBJ))])
    assert error_of(r) == (422, "scene.shapes[1].mesh.file")
    # with their folders they are told apart
    r = post(cluster, files=[("job", (None, json.dumps(body(scene)))), ("files", ("x/a/tri.obj", TRIANGLE_OBJ)),
                             ("files", ("x/b/tri.obj", TRIANGLE_OBJ + b"\n"))])
    assert r.status_code == 201, r.text


def test_snell_submit_uses_the_service_tile_size_and_a_token(cluster, tmp_path):
    scene = tmp_path / "quad.json"
    scene.write_text(json.dumps(SCENE))
    argv = [str(VENV_BIN / "snell-submit"), str(scene), "--server", cluster.url, "--render", "pt:pt:spp=2"]
    refused = subprocess.run(argv, capture_output=True, text=True, timeout=60, env=child_env(SNELL_TOKEN=""))
    assert refused.returncode == 2 and "Authorization:" in refused.stderr
    (tmp_path / "token").write_text(cluster.tokens["bob"] + "\n")
    run = subprocess.run(argv + ["--token-file", str(tmp_path / "token")], capture_output=True, text=True,
                         timeout=60, env=child_env())
    assert run.returncode == 0, run.stderr
    job_id = run.stdout.split()[1].rstrip(":")
    job = get(cluster, f"/api/v1/jobs/{job_id}", who="bob").json()
    assert job["owner"] == "bob" and job["tile_size"] == JobCreate.model_fields["tile_size"].default
