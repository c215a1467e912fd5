"""snell-submit: send a scene to a Snell coordinator, follow it, fetch the EXRs.

    snell-submit SCENE.json [--server URL] [--token-file PATH] [--render NAME:INTEGRATOR:key=value,...]
                 [--spp N] [--passes N] [--seed N] [--tile-size N] [--wait] [-o DIR]

A --render's keys spp, passes, time_budget_s, target_rel_error and preset set
its budget; every other key is an integrator parameter. Mesh files the scene
names are uploaded with the job (paths relative to the scene file). The API
token is the first line of --token-file, or $SNELL_TOKEN. Exit codes:
0 done, 1 the job failed or was cancelled, 2 bad input (the API's field: message,
a missing or refused token included), 3 the server could not be reached.
"""
import argparse
import json
import os
import sys
import time
from pathlib import Path

import httpx

from .queue.status import FINAL as FINAL_STATUSES
from .schemas import JobCreate

BUDGET_KEYS = ("spp", "passes", "time_budget_s", "target_rel_error", "preset")
FINAL = tuple(s.value for s in FINAL_STATUSES)
BUSY_TRIES = 6  # a 429 or 503 is retried after its Retry-After, this many times in all


class BadInput(Exception):
    pass


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="snell-submit", description=__doc__.split("\n\n")[0])
    p.add_argument("scene", type=Path, help="scene JSON (snell.v1.Scene)")
    p.add_argument("--server", default="http://127.0.0.1:8080", help="coordinator URL (default %(default)s)")
    p.add_argument("--render", action="append", default=[], metavar="NAME:INTEGRATOR:key=value,...",
                   help="a render of the scene (repeatable); default: pt:pt")
    p.add_argument("--spp", type=int, default=64, help="budget of pt renders that set none (default %(default)s)")
    p.add_argument("--passes", type=int, default=16, help="budget of pm renders that set none (default %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tile-size", type=int, default=None,
                   help=f"tile edge in pixels (default: the service's, {JobCreate.model_fields['tile_size'].default})")
    p.add_argument("--token-file", type=Path, help="file whose first line is the API token (default: $SNELL_TOKEN)")
    p.add_argument("--wait", action="store_true", help="follow the job and download its EXRs when it ends")
    p.add_argument("-o", "--output", type=Path, default=Path("."), help="where --wait puts the EXRs")
    return p.parse_args(argv)


def value(text: str):
    """A --render value: JSON when it parses (8, 0.5, true), else the text."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_render(spec: str, spp: int, passes: int) -> dict:
    parts = spec.split(":", 2)
    if len(parts) < 2 or not parts[0] or not parts[1]:
        raise BadInput(f"--render {spec!r}: expected NAME:INTEGRATOR[:key=value,...]")
    render = {"name": parts[0], "integrator": parts[1], "params": {}}
    for item in filter(None, (parts[2] if len(parts) == 3 else "").split(",")):
        key, sep, text = item.partition("=")
        if not sep:
            raise BadInput(f"--render {spec!r}: {item!r} is not key=value")
        (render if key in BUDGET_KEYS else render["params"])[key] = value(text)
    if not any(k in render for k in BUDGET_KEYS):
        render.update({"spp": spp} if render["integrator"] == "pt" else {"passes": passes})
    return render


def mesh_uploads(scene: dict, base: Path) -> dict[str, bytes]:
    """The mesh files a scene names, read relative to the scene file, by their name in the scene."""
    files = {}
    for i, shape in enumerate(scene.get("shapes", [])):
        name = (shape.get("mesh") or {}).get("file")
        if name and not (shape["mesh"].get("blob")):
            path = base / name
            if not path.is_file():
                raise BadInput(f"shapes[{i}].mesh.file: cannot read {path}")
            files[name] = path.read_bytes()
    return files


def read_token(token_file: Path | None) -> str | None:
    """The API token: the first line of token_file, else $SNELL_TOKEN, else None."""
    if token_file is not None:
        try:
            return token_file.read_text().splitlines()[0].strip()
        except (OSError, IndexError) as e:
            raise BadInput(f"--token-file {token_file}: {e if isinstance(e, OSError) else 'empty'}") from None
    return os.environ.get("SNELL_TOKEN") or None


def post_job(client: httpx.Client, job: dict, files: dict[str, bytes]) -> httpx.Response:
    """POST the job; a 429 or 503 (a limit, or Redis restarting) waits its Retry-After and tries again."""
    for attempt in range(BUSY_TRIES):
        if files:
            parts = [("job", (None, json.dumps(job), "application/json"))]
            parts += [("files", (name, data, "application/octet-stream")) for name, data in files.items()]
            r = client.post("/api/v1/jobs", files=parts)
        else:
            r = client.post("/api/v1/jobs", json=job)
        if r.status_code not in (429, 503) or attempt == BUSY_TRIES - 1:
            return r
        wait = min(30.0, float(r.headers.get("retry-after", "1") or 1))
        print(f"snell-submit: {r.status_code} {error_text(r)}; retrying in {wait:g} s", file=sys.stderr)
        time.sleep(wait)
    return r


def submit(client: httpx.Client, job: dict, files: dict[str, bytes]) -> dict:
    r = post_job(client, job, files)
    if 400 <= r.status_code < 500:
        raise BadInput(error_text(r))
    r.raise_for_status()
    return r.json()


def error_text(r: httpx.Response) -> str:
    """"field: message" of an API error body (or its text)."""
    try:
        detail = r.json().get("detail", {})
    except ValueError:
        return r.text
    return f"{detail.get('field') or '(request)'}: {detail.get('message', r.text)}"


def fraction(render: dict) -> float:
    """How far a render is, 0..1, whatever its budget."""
    if render["status"] == "done":
        return 1.0
    budget = render["budget"]
    if render["passes_total"]:
        done = render["passes_done"] + render["tiles_done_current_pass"] / max(1, render["tiles_per_pass"])
        return min(1.0, done / render["passes_total"])
    if "time_budget_s" in budget:
        return min(1.0, render["elapsed_s"] / budget["time_budget_s"])
    err = render["rel_error"]
    return min(1.0, (budget["target_rel_error"] / err) ** 2) if err else 0.0  # error ~ 1/sqrt(samples)


def progress_line(job: dict) -> str:
    bars = []
    for r in job["renders"]:
        f = fraction(r)
        err = f" err {r['rel_error']:.3g}" if r["rel_error"] is not None else ""
        bars.append(f"{r['name']} [{'#' * int(20 * f):<20}] {100 * f:3.0f}% {r['samples']} spp {r['elapsed_s']:.1f}s{err}")
    return " | ".join(bars)


def follow(client: httpx.Client, job: dict) -> dict:
    """Follow the job's event stream (resuming after a dropped connection) until it ends."""
    tty, last_print, last_id = sys.stderr.isatty(), 0.0, None
    while job["status"] not in FINAL:
        try:
            headers = {"Last-Event-ID": last_id} if last_id else {}
            with client.stream("GET", f"/api/v1/jobs/{job['id']}/events", headers=headers, timeout=60) as stream:
                if 400 <= stream.status_code < 500:
                    stream.read()
                    raise BadInput(error_text(stream))
                event = {}
                for line in stream.iter_lines():
                    if line.startswith(":"):
                        continue
                    if line:
                        key, _, val = line.partition(": ")
                        event[key] = val
                        continue
                    last_id = event.get("id", last_id)
                    if event.get("event") in ("status", "end"):
                        job = json.loads(event["data"])
                    now = time.monotonic()
                    if tty or now - last_print > 2 or job["status"] in FINAL:
                        print(("\r" if tty else "") + progress_line(job), end="" if tty else "\n", file=sys.stderr)
                        last_print = now
                    event = {}
                    if job["status"] in FINAL:
                        break
        except httpx.TransportError:
            time.sleep(1)
            job = client.get(f"/api/v1/jobs/{job['id']}").json()
    if tty:
        print(file=sys.stderr)
    return job


def download(client: httpx.Client, job: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for r in job["renders"]:
        path = out / f"{job['id']}-{r['name']}.exr"
        resp = client.get(f"/api/v1/jobs/{job['id']}/renders/{r['name']}.exr")
        resp.raise_for_status()
        path.write_bytes(resp.content)
        paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    try:
        scene = json.loads(args.scene.read_text())
    except (OSError, ValueError) as e:
        raise BadInput(f"scene: {e}") from None
    renders = [parse_render(s, args.spp, args.passes) for s in args.render or ["pt:pt"]]
    job = {"scene": scene, "renders": renders, "seed": args.seed, "name": args.scene.stem[:64]}
    if args.tile_size is not None:  # else the service's default
        job["tile_size"] = args.tile_size
    token = read_token(args.token_file)
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    with httpx.Client(base_url=args.server.rstrip("/"), timeout=60, headers=headers) as client:
        job = submit(client, job, mesh_uploads(scene, args.scene.resolve().parent))
        print(f"job {job['id']}: {args.server.rstrip('/')}/api/v1/jobs/{job['id']}")
        print(f"viewer: {args.server.rstrip('/')}/#job={job['id']}")
        if not args.wait:
            return 0
        job = follow(client, job)
        if job["status"] != "done":
            error = job.get("error") or {}
            print(f"job {job['status']}: {error.get('field') or '(job)'}: {error.get('message', '')}", file=sys.stderr)
            return 1
        for path in download(client, job, args.output):
            print(path)
    return 0


def main(argv=None) -> None:
    args = parse_args(argv)
    try:
        sys.exit(run(args))
    except BadInput as e:
        print(f"snell-submit: {e}", file=sys.stderr)
        sys.exit(2)
    except httpx.HTTPError as e:
        print(f"snell-submit: {args.server}: {e}", file=sys.stderr)
        sys.exit(3)
