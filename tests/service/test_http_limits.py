"""Per-principal limits, kept in Redis, so two coordinators enforce one budget:
a request rate with a burst, unfinished jobs, and queued work (pixels x samples).
Past a limit: 429 with Retry-After; a job that could never fit: 422."""
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from test_http_auth import JOB  # 16 x 16 pixels, 1 spp


def job_of(spp: int) -> dict:
    return {**JOB, "renders": [{"name": "pt", "integrator": "pt", "spp": spp}]}


def post(url: str, cluster, job=JOB, who="alice") -> httpx.Response:
    return httpx.post(f"{url}/api/v1/jobs", json=job, headers=cluster.headers(who), timeout=30)


@pytest.fixture
def two(make_cluster):
    """Two coordinators on one Redis; alice has a burst of 5 requests, then one per 10 s."""
    return make_cluster(coordinators=2, rate_limit_rps=0.1, rate_limit_burst=5)


def test_the_request_rate_is_one_budget_across_coordinators(two):
    urls = [c.url for c in two.coordinators]
    statuses = [httpx.get(f"{urls[i % 2]}/api/v1/params", headers=two.headers()).status_code for i in range(12)]
    assert statuses[:5] == [200] * 5 and set(statuses[5:]) == {429}
    r = httpx.get(f"{urls[0]}/api/v1/params", headers=two.headers())
    assert r.status_code == 429 and 1 <= int(r.headers["retry-after"]) <= 10
    assert "requests per second" in r.json()["detail"]["message"]
    # another principal has a budget of its own
    assert httpx.get(f"{urls[1]}/api/v1/params", headers=two.headers("bob")).status_code == 200


def test_unfinished_jobs_are_limited_atomically_across_coordinators(make_cluster):
    cluster = make_cluster(coordinators=2, quota_jobs=3, quota_retry_after_s=7)
    urls = [c.url for c in cluster.coordinators]
    with ThreadPoolExecutor(12) as pool:  # all at once, half through each coordinator
        replies = list(pool.map(lambda i: post(urls[i % 2], cluster), range(12)))
    statuses = sorted(r.status_code for r in replies)
    assert statuses == [201] * 3 + [429] * 9
    refused = next(r for r in replies if r.status_code == 429)
    assert refused.headers["retry-after"] == "7" and "unfinished jobs" in refused.json()["detail"]["message"]
    assert post(urls[0], cluster, who="bob").status_code == 201  # bob's own quota
    # a job that ends makes room
    first = next(r for r in replies if r.status_code == 201).json()["id"]
    assert httpx.delete(f"{urls[1]}/api/v1/jobs/{first}", headers=cluster.headers()).status_code == 200
    assert post(urls[0], cluster).status_code == 201
    assert post(urls[1], cluster).status_code == 429


def test_queued_work_is_limited_and_a_job_too_big_for_it_is_422(make_cluster):
    pixels = 16 * 16
    cluster = make_cluster(quota_work=pixels * 10, quota_open_samples=4)
    assert post(cluster.url, cluster, job_of(8)).status_code == 201
    r = post(cluster.url, cluster, job_of(4))  # 8 + 4 > 10
    assert r.status_code == 429 and "pixel-samples" in r.json()["detail"]["message"]
    assert post(cluster.url, cluster, job_of(2)).status_code == 201  # 8 + 2 fits
    too_big = post(cluster.url, cluster, job_of(11), who="bob")
    assert too_big.status_code == 422 and too_big.json()["detail"]["field"] == "renders"
    # an open-ended render counts quota_open_samples per pixel
    timed = {**JOB, "renders": [{"name": "t", "integrator": "pt", "time_budget_s": 5}]}
    assert post(cluster.url, cluster, timed, who="bob").status_code == 201
    assert post(cluster.url, cluster, job_of(7), who="bob").status_code == 429  # 4 + 7 > 10


def test_the_blobs_a_principal_may_name_are_bounded_newest_first(make_cluster):
    """With room for 3 grants, the 4th and 5th uploads push out the oldest two: those
    are no longer readable or nameable by that principal (a 404 naming sha256, a 422
    naming the mesh), while a grant refreshed by use is kept. Without the bound the
    record grew by one entry per upload, forever."""
    cluster = make_cluster(max_blob_grants=3)
    url, h = cluster.url, cluster.headers()

    def upload(i: int) -> str:
        r = httpx.post(f"{url}/api/v1/blobs", content=f"v 0 0 0\nv 1 0 0\nv 0 {i + 1} 0\nf 1 2 3\n".encode(),
                       headers={**h, "content-type": "application/octet-stream"}, timeout=30)
        assert r.status_code == 201, r.text
        return r.json()["sha256"]

    def job_naming(sha: str) -> dict:
        return {**JOB, "scene": {**JOB["scene"], "shapes": [{"mesh": {"blob": sha, "file": "m.obj"}}]}}

    shas = [upload(i) for i in range(3)]
    assert post(url, cluster, job_naming(shas[0])).status_code == 201  # uses (refreshes) the oldest
    shas += [upload(i) for i in range(3, 5)]
    readable = [httpx.head(f"{url}/api/v1/blobs/{s}", headers=h).status_code for s in shas]
    assert readable == [200, 404, 404, 200, 200]
    r = post(url, cluster, job_naming(shas[1]))
    assert r.status_code == 422 and r.json()["detail"]["field"].startswith("scene.shapes[0].mesh")
    assert cluster.redis.client().zcard("snell:owner:alice:blob_grants") == 3
