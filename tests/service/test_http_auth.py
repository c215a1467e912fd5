"""Who may call what, on a real coordinator and redis-server: bearer tokens from the
cluster's tokens file (tests/cluster.py), ownership of jobs and blobs, roles, and
the refusal to bind beyond loopback without authentication."""
import hashlib
import secrets
import subprocess
import time

import httpx
import pytest

from cluster import VENV_BIN, Cluster, child_env, free_port
from snell_service.core.auth import Role
from snell_service.main import binding_refusal, parse_settings
from snell_service.core.auth import TokenSource
from snell_service.tokens import add_token

SCENE = {"camera": {"width": 16, "height": 16},
         "shapes": [{"quad": {"corner": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}}]}
JOB = {"scene": SCENE, "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 16}
MESH = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
CALLERS = ("none", "wrong", "worker", "alice", "bob", "admin")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    web = tmp_path_factory.mktemp("web")
    (web / "index.html").write_text("<title>viewer</title>")
    with Cluster(tmp_path_factory.mktemp("logs"), web_dir=web) as c:
        yield c


def auth(cluster, who: str) -> dict:
    if who == "none":
        return {}
    if who == "wrong":
        return {"Authorization": "Bearer snell_" + "x" * 43}
    return cluster.headers(who)


@pytest.fixture(scope="module")
def alices(cluster):
    """A job and a blob of alice's, and a job of hers to cancel."""
    job = httpx.post(f"{cluster.url}/api/v1/jobs", json=JOB, headers=cluster.headers("alice"), timeout=30).json()
    spare = httpx.post(f"{cluster.url}/api/v1/jobs", json=JOB, headers=cluster.headers("alice"), timeout=30).json()
    blob = httpx.post(f"{cluster.url}/api/v1/blobs", content=MESH, headers=cluster.headers("alice")).json()["sha256"]
    return {"job": job["id"], "spare": spare["id"], "blob": blob}


# For each route: (method, OpenAPI path, the concrete path, the status for alice (the owner),
# bob (another user), admin). Everyone without a valid token gets 401, a worker token 403.
OWNED, OTHER_USER = "owner", "other"
MATRIX = [
    ("POST", "/api/v1/jobs", "/api/v1/jobs", 201, 201, 201),
    ("GET", "/api/v1/jobs", "/api/v1/jobs", 200, 200, 200),
    ("GET", "/api/v1/jobs/{job_id}", "/api/v1/jobs/{job}", 200, 404, 200),
    ("GET", "/api/v1/jobs/{job_id}/renders/{name}.exr", "/api/v1/jobs/{job}/renders/pt.exr", 200, 404, 200),
    ("GET", "/api/v1/jobs/{job_id}/renders/{name}/tiles/{index}.exr", "/api/v1/jobs/{job}/renders/pt/tiles/0.exr",
     200, 404, 200),
    ("GET", "/api/v1/jobs/{job_id}/renders/{name}/history", "/api/v1/jobs/{job}/renders/pt/history", 200, 404, 200),
    ("GET", "/api/v1/jobs/{job_id}/events", "/api/v1/jobs/{job}/events", 200, 404, 200),
    ("DELETE", "/api/v1/jobs/{job_id}", "/api/v1/jobs/{spare}", 200, 404, 200),
    ("GET", "/api/v1/workers", "/api/v1/workers", 403, 403, 200),
    ("POST", "/api/v1/blobs", "/api/v1/blobs", 201, 201, 201),
    ("GET", "/api/v1/blobs/{sha256}", "/api/v1/blobs/{blob}", 200, 404, 200),
    ("HEAD", "/api/v1/blobs/{sha256}", "/api/v1/blobs/{blob}", 200, 404, 200),
    ("GET", "/api/v1/params", "/api/v1/params", 200, 200, 200),
    ("GET", "/api/v1/scenes/examples", "/api/v1/scenes/examples", 200, 200, 200),
    ("GET", "/api/v1/scenes/examples/{name}", "/api/v1/scenes/examples/cornell", 200, 200, 200),
    ("GET", "/metrics", "/metrics", 403, 403, 200),
]
PUBLIC = [("GET", "/healthz"), ("GET", "/openapi.json"), ("GET", "/docs"), ("GET", "/")]


def call(cluster, method: str, path: str, headers: dict) -> int:
    kw = {}
    if method == "POST":
        # a blob of the caller's own (not alice's content, which bob must not come to own here)
        kw = {"json": JOB} if path.endswith("/jobs") else {"content": MESH + f"# {secrets.token_hex(8)}\n".encode()}
    if path.endswith("/events"):
        with httpx.stream(method, f"{cluster.url}{path}", headers=headers, timeout=10) as r:
            return r.status_code  # the stream is closed without reading it
    return httpx.request(method, f"{cluster.url}{path}", headers=headers, timeout=30, **kw).status_code


def test_the_matrix_covers_every_route(cluster):
    spec = httpx.get(f"{cluster.url}/openapi.json").json()
    routes = {(m.upper(), p) for p, ops in spec["paths"].items() for m in ops}
    covered = {(m, p) for m, p, *_ in MATRIX} | set(PUBLIC)
    assert routes - covered == set(), "routes without an auth matrix entry"


@pytest.mark.parametrize("who", CALLERS)
@pytest.mark.parametrize("method, route, path, owner, other, admin", MATRIX, ids=[f"{m} {p}" for m, p, *_ in MATRIX])
def test_auth_matrix(cluster, alices, who, method, route, path, owner, other, admin):
    expected = {"none": 401, "wrong": 401, "worker": 403, "alice": owner, "bob": other, "admin": admin}[who]
    if method == "DELETE" and who in ("alice", "admin"):
        # each cancels a job of alice's of its own, so the order of the cases does not matter
        path = "/api/v1/jobs/" + httpx.post(f"{cluster.url}/api/v1/jobs", json=JOB, timeout=30,
                                            headers=cluster.headers("alice")).json()["id"]
    status = call(cluster, method, path.format(**alices), auth(cluster, who))
    assert status == expected


@pytest.mark.parametrize("method, path", PUBLIC)
def test_public_routes_need_no_token(cluster, method, path):
    assert httpx.request(method, f"{cluster.url}{path}", timeout=10).status_code == 200


def test_401_names_the_header_and_asks_for_a_bearer_token(cluster):
    r = httpx.get(f"{cluster.url}/api/v1/jobs")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert r.json()["detail"]["field"] == "Authorization"
    r = httpx.get(f"{cluster.url}/api/v1/jobs", headers={"Authorization": "Basic YWxpY2U6eA=="})
    assert r.status_code == 401


def test_a_token_in_the_url_is_not_read(cluster):
    token = cluster.tokens["alice"]
    for query in (f"token={token}", f"access_token={token}", f"authorization=Bearer%20{token}"):
        assert httpx.get(f"{cluster.url}/api/v1/jobs?{query}").status_code == 401


def test_users_list_only_their_jobs_and_admins_all(cluster, alices):
    bobs = httpx.post(f"{cluster.url}/api/v1/jobs", json=JOB, headers=cluster.headers("bob"), timeout=30).json()
    listed = {who: [j["id"] for j in httpx.get(f"{cluster.url}/api/v1/jobs", headers=cluster.headers(who)).json()["jobs"]]
              for who in ("alice", "bob", "admin")}
    assert alices["job"] in listed["alice"] and bobs["id"] not in listed["alice"]
    assert bobs["id"] in listed["bob"] and alices["job"] not in listed["bob"]
    assert {alices["job"], bobs["id"]} <= set(listed["admin"])
    owners = {j["owner"] for j in httpx.get(f"{cluster.url}/api/v1/jobs", headers=cluster.headers("bob")).json()["jobs"]}
    assert owners == {"bob"}


def test_a_scene_may_name_only_its_principals_blobs(cluster, alices):
    scene = {**SCENE, "shapes": [{"mesh": {"blob": alices["blob"]}}]}
    job = {**JOB, "scene": scene}
    assert httpx.post(f"{cluster.url}/api/v1/jobs", json=job, headers=cluster.headers("alice")).status_code == 201
    r = httpx.post(f"{cluster.url}/api/v1/jobs", json=job, headers=cluster.headers("bob"))
    assert r.status_code == 422 and r.json()["detail"]["field"] == "scene.shapes[0].mesh.blob"
    # the same content uploaded by bob is his to use too
    assert httpx.post(f"{cluster.url}/api/v1/blobs", content=MESH, headers=cluster.headers("bob")).json()[
        "sha256"] == hashlib.sha256(MESH).hexdigest()
    assert httpx.post(f"{cluster.url}/api/v1/jobs", json=job, headers=cluster.headers("bob")).status_code == 201


def test_tokens_added_to_the_file_work_without_a_restart(cluster):
    token = add_token(cluster.tokens_file, "carol", Role.USER)
    headers = {"Authorization": f"Bearer {token}"}

    def accepted():
        return httpx.get(f"{cluster.url}/api/v1/jobs", headers=headers).status_code == 200
    deadline = time.monotonic() + 10
    while not accepted():
        assert time.monotonic() < deadline, "the new token was never accepted"
        time.sleep(0.2)
    assert httpx.get(f"{cluster.url}/api/v1/jobs", headers=headers).json()["jobs"] == []


def coordinator_argv(*extra: str) -> list[str]:
    return [str(VENV_BIN / "snell-coordinator"), "--redis-url", "redis://127.0.0.1:1/0",
            "--http-port", str(free_port()), "--grpc-port", str(free_port()), *extra]


@pytest.mark.parametrize("flag", ["--http-host", "--grpc-host"])
def test_binding_beyond_loopback_without_tokens_refuses_to_start(flag):
    run = subprocess.run(coordinator_argv(flag, "0.0.0.0"), capture_output=True, text=True, timeout=60,
                         env=child_env())
    assert run.returncode == 2
    assert "refusing to bind" in run.stderr and "0.0.0.0" in run.stderr and "--insecure" in run.stderr


def test_insecure_is_a_boolean_flag_that_allows_it(tmp_path):
    tokens = TokenSource(None)
    wide = parse_settings(["--http-host", "0.0.0.0"])
    assert wide.insecure is False and "HTTP 0.0.0.0" in binding_refusal(wide, tokens)
    assert parse_settings(["--http-host", "0.0.0.0", "--insecure"]).insecure is True
    assert binding_refusal(parse_settings(["--http-host", "0.0.0.0", "--insecure"]), tokens) is None
    assert parse_settings(["--insecure", "--no-insecure"]).insecure is False
    # with tokens the wide bind is fine; loopback always is
    add_token(tmp_path / "t.json", "a", Role.ADMIN)
    assert binding_refusal(wide, TokenSource(tmp_path / "t.json")) is None
    assert binding_refusal(parse_settings(["--http-host", "::1", "--grpc-host", "localhost"]), tokens) is None


def test_without_tokens_loopback_is_open_but_only_by_loopback_names(make_cluster, tmp_path):
    """A developer's coordinator with no tokens at all: every loopback caller is an
    admin, but a Host that is not a loopback name (DNS rebinding) is refused, and
    writes need the X-Snell-Request header (no cross-site form can send it)."""
    c = make_cluster(tokens_file=None)
    assert httpx.get(f"{c.url}/api/v1/jobs").status_code == 200
    assert httpx.get(f"{c.url}/api/v1/jobs", headers={"Host": "rebind.example:80"}).status_code == 403
    assert httpx.post(f"{c.url}/api/v1/jobs", json=JOB).status_code == 403
    r = httpx.post(f"{c.url}/api/v1/jobs", json=JOB, headers={"X-Snell-Request": "1"})
    assert r.status_code == 201 and r.json()["owner"] == "anonymous"


def test_insecure_without_tokens_serves_any_host(make_cluster):
    """--insecure is for a coordinator deliberately open on a network: its callers use
    the machine's own names and addresses as Host."""
    c = make_cluster(tokens_file=None, insecure=True)
    assert httpx.get(f"{c.url}/api/v1/jobs", headers={"Host": "render-farm.lan:8080"}).status_code == 200
