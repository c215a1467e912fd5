"""Cross-origin defences as a browser meets them: Debian's Chromium (Playwright) on
pages served from other ports of 127.0.0.1, against a real coordinator. A page
whose origin is not allowed cannot submit a job by any means (a CORS fetch even
with a valid token, a no-cors text/plain POST, a multipart form); a page of an
origin in `cors_origins` can, and reads the answer."""
import httpx
import pytest

from cluster import serve_directory
from web.viewer_browser import chromium

JOB = {"scene": {"camera": {"width": 16, "height": 16},
                 "shapes": [{"quad": {"corner": [0, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}}]},
       "renders": [{"name": "pt", "integrator": "pt", "spp": 1}], "tile_size": 16}

ATTACKS = """async ([url, token, job]) => {
  const out = {};
  try {
    const r = await fetch(url + '/api/v1/jobs', {method: 'POST', body: JSON.stringify(job),
      headers: {'Authorization': 'Bearer ' + token, 'Content-Type': 'application/json'}});
    out.cors = r.status;
    out.body = await r.json();
  } catch (e) { out.cors = 'blocked'; }
  await fetch(url + '/api/v1/jobs', {method: 'POST', mode: 'no-cors', body: JSON.stringify(job),
    headers: {'Content-Type': 'text/plain'}}).catch(() => null);
  const form = new FormData();
  form.append('job', JSON.stringify(job));
  await fetch(url + '/api/v1/jobs', {method: 'POST', mode: 'no-cors', body: form}).catch(() => null);
  return out;
}"""


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def jobs(cluster) -> list[str]:
    return [j["id"] for j in httpx.get(f"{cluster.url}/api/v1/jobs", headers=cluster.headers("admin")).json()["jobs"]]


def attack(browser, origin: str, cluster) -> tuple[dict, list[tuple[str, int]]]:
    """Run ATTACKS on a page of `origin`; returns its result and the coordinator's answers seen."""
    context = browser.new_context()
    page = context.new_page()
    seen = []
    page.on("response", lambda r: seen.append((r.request.method, r.status)) if r.url.startswith(cluster.url) else None)
    try:
        page.goto(f"{origin}/page.html")
        return page.evaluate(ATTACKS, [cluster.url, cluster.tokens["alice"], JOB]), seen
    finally:
        context.close()


def test_cross_origin_posts_are_refused_and_allowed_origins_are_served(make_cluster, browser, tmp_path):
    (tmp_path / "page.html").write_text("<!doctype html><title>another site</title>")
    with serve_directory(tmp_path) as evil, serve_directory(tmp_path) as friend:
        cluster = make_cluster(cors_origins=[friend])
        result, seen = attack(browser, evil, cluster)
        assert result["cors"] == "blocked"
        assert seen and all(status == 403 for _method, status in seen), seen
        assert jobs(cluster) == []  # nothing reached a handler
        result, seen = attack(browser, friend, cluster)
        assert result["cors"] == 201 and result["body"]["owner"] == "alice"
        # the two no-cors POSTs carry no token: refused by the CSRF rules and auth, not run
        assert sorted(status for method, status in seen if method == "POST") == [201, 401, 415], seen
        assert jobs(cluster) == [result["body"]["id"]]


def test_the_viewer_is_served_with_its_content_security_policy(make_cluster, tmp_path):
    web = tmp_path / "web"
    web.mkdir()
    (web / "index.html").write_text("<title>viewer</title>")
    cluster = make_cluster(web_dir=web)
    page = httpx.get(f"{cluster.url}/")
    csp = page.headers["content-security-policy"]
    for directive in ("default-src 'self'", "script-src 'self'", "object-src 'none'", "frame-ancestors 'none'",
                      "connect-src 'self'", "worker-src 'self' blob:", "base-uri 'none'"):
        assert directive in csp
    assert page.headers["x-content-type-options"] == "nosniff" and page.headers["x-frame-options"] == "DENY"
    assert page.headers["referrer-policy"] == "no-referrer"
    api = httpx.get(f"{cluster.url}/api/v1/jobs", headers=cluster.headers())
    assert api.headers["x-content-type-options"] == "nosniff" and api.headers["cache-control"] == "no-store"
