"""The job form in Chromium against the real service: uploads (files picked one
by one, a folder, a zip) matched to the scene's meshes, and rejected
submissions shown with the service's own field and message, the field's
control highlighted."""
import io
import json
import shutil
import zipfile

import pytest

from cluster import SCENES
from viewer_browser import artifact
from viewer_page import (JOB_TIMEOUT_S, fill_render_row, lit_fraction, open_viewer, shot, submit_form,
                         wait_synced)

TRIANGLE_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
GLASS_MESH = "meshes/glass_blob.obj"  # what glass.json names


def upload_form(page, cluster, scene_file=None, meshes=(), folder=None, renders=1, size=(48, 36)):
    """Fill the form for an upload: the scene file, mesh files or a zip, or a folder."""
    open_viewer(page, cluster)
    page.select_option("#scene-source", "__upload__")
    if scene_file:
        page.set_input_files("#scene-file", str(scene_file))
    if meshes:
        page.set_input_files("#mesh-files", [str(m) for m in meshes])
    if folder:
        page.set_input_files("#mesh-folder", str(folder))
    if size:
        page.fill("#width", str(size[0]))
        page.fill("#height", str(size[1]))
    page.fill("#tile-size", "16")
    while page.locator(".render-row").count() > renders:
        page.locator(".render-row").last.locator(".r-remove").click()
    fill_render_row(page, 0, budget="spp", value=4)


# --- the shipped glass scene with its mesh ------------------------------------------------

def test_glass_with_its_mesh_picked_by_name_renders(cluster, page, tmp_path):
    """#14: the browser sent the bare name `glass_blob.obj`, and the scene says `meshes/glass_blob.obj`."""
    mesh = tmp_path / "glass_blob.obj"
    shutil.copy(SCENES / GLASS_MESH, mesh)
    upload_form(page, cluster, SCENES / "glass.json", [mesh])
    answer = submit_form(page)
    assert answer["status"] == 201, answer
    job_id = answer["body"]["id"]
    assert answer["body"]["name"] == "glass"
    assert cluster.wait_job(job_id, JOB_TIMEOUT_S)["status"] == "done"
    wait_synced(page, job_id)
    img = shot(page, '#panels .panel[data-render="pt"]', "upload-glass.png")
    assert lit_fraction(img) > 0.2


def glass_tree(root):
    """A folder as a user keeps it: the scene, its mesh where it says, and other files
    (another scene, and a stale mesh of the same name elsewhere)."""
    (root / "meshes").mkdir(parents=True)
    shutil.copy(SCENES / "glass.json", root / "glass.json")
    shutil.copy(SCENES / GLASS_MESH, root / GLASS_MESH)
    (root / "old").mkdir()
    (root / "old" / "glass_blob.obj").write_bytes(b"# stale\n" + TRIANGLE_OBJ)
    shutil.copy(SCENES / "cornell.json", root / "cornell.json")
    return root


def sent_files(request) -> list[bytes]:
    body = request.post_data_buffer
    return [part.split(b"\r\n", 1)[0] for part in body.split(b'filename="')[1:]]


@pytest.mark.parametrize("how", ["folder", "zip"])
def test_glass_from_a_folder_or_a_zip_sends_the_mesh_the_scene_names(how, cluster, page, tmp_path):
    root = glass_tree(tmp_path / "scenes")
    if how == "folder":
        upload_form(page, cluster, folder=root)
    else:
        zipped = tmp_path / "scenes.zip"
        with zipfile.ZipFile(zipped, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():
                    z.write(f, f"scenes/{f.relative_to(root)}")
        upload_form(page, cluster, meshes=[zipped])
    page.wait_for_function("() => [...document.querySelector('#scene-pick').options].length === 2")
    page.select_option("#scene-pick", "glass.json" if how == "folder" else "scenes/glass.json")
    with page.expect_request(lambda r: r.url.endswith("/api/v1/jobs") and r.method == "POST") as request:
        answer = submit_form(page)
    assert answer["status"] == 201, answer
    # One file part, named as the scene names it, holding the mesh beside the scene (not the stale one).
    assert sent_files(request.value) == [f'{GLASS_MESH}"'.encode()], sent_files(request.value)
    assert b"# stale" not in request.value.post_data_buffer
    job = cluster.job(answer["body"]["id"])
    assert job["name"] == "glass"
    cluster.wait_job(job["id"], JOB_TIMEOUT_S)


# --- rejected submissions -----------------------------------------------------------------

def upload_case(name: str, tmp_path):
    """(scene, mesh files, expected field) of one bad upload; a str scene is the file's text."""
    if name == "not_json":
        return '{"shapes": [', [], "scene"
    if name == "bad_ior":
        scene = json.loads((SCENES / "underwater.json").read_text())
        water = next(i for i, s in enumerate(scene["shapes"]) if "dielectric" in s.get("material", {}))
        scene["shapes"][water]["material"]["dielectric"]["ior"] = -1
        return scene, [], f"scene.shapes[{water}].material.dielectric.ior"
    if name == "unknown_field":
        scene = json.loads((SCENES / "cornell.json").read_text())
        scene["shapes"][2]["material"]["diffuse"]["albedo"] = [1, 1, 1]
        return scene, [], "scene.shapes[2].material.diffuse.albedo"
    scene = {"camera": {"width": 32, "height": 32, "position": [0.3, 0.3, 2]},
             "shapes": [{"mesh": {"file": "tri.obj"}}], "lights": [{"environment": {}}]}
    if name == "mesh_not_uploaded":
        return scene, [], "scene.shapes[0].mesh.file"
    other = tmp_path / "other.obj"
    other.write_bytes(TRIANGLE_OBJ)
    tri = tmp_path / "tri.obj"
    tri.write_bytes(TRIANGLE_OBJ)
    return scene, [tri, other], "upload"


# The control each case's field names: the scene file, or the mesh picker.
UPLOAD_CONTROL = {"not_json": "#scene-file", "bad_ior": "#scene-file", "unknown_field": "#scene-file",
                  "mesh_not_uploaded": "#mesh-files", "extra_mesh": "#mesh-files"}


def assert_shown_as_the_service_said(page, answer, field, control):
    assert 400 <= answer["status"] < 500, answer
    detail = answer["body"]["detail"]
    assert detail["field"] == field, detail
    box = page.locator("#submit-error")
    box.wait_for(state="visible")
    assert box.text_content() == f"{detail['field']}: {detail['message']}"
    assert box.get_attribute("data-field") == field
    marked = page.locator("#job-form .invalid")
    assert marked.count() == 1, f"{marked.count()} controls highlighted"
    assert marked.evaluate("(e, sel) => e === document.querySelector(sel)", control), (field, control)
    assert marked.get_attribute("aria-invalid") == "true"


@pytest.mark.parametrize("case", list(UPLOAD_CONTROL))
def test_bad_upload_shows_the_field_path_error_and_marks_its_control(case, cluster, page, tmp_path):
    scene, meshes, field = upload_case(case, tmp_path)
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(scene if isinstance(scene, str) else json.dumps(scene))
    upload_form(page, cluster, scene_file, meshes, size=None)
    answer = submit_form(page)
    assert_shown_as_the_service_said(page, answer, field, UPLOAD_CONTROL[case])
    page.screenshot(path=artifact(f"bad-upload-{case}.png"), full_page=True)


# (form edits, the field the service names, the control that gets marked)
FORM_CASES = {
    "negative_width": ({"#width": "-5"}, "scene.camera.width", "#width"),
    "small_tiles": ({"#tile-size": "1"}, "tile_size", "#tile-size"),
    "negative_spp": ({".render-row >> nth=0 >> .r-budget-value": "-1"}, "renders[0].spp",
                     ".render-row:nth-child(1) .r-budget-value"),
    "bad_name": ({".render-row >> nth=1 >> .r-name": "no spaces"}, "renders[1].name", ".render-row:nth-child(2) .r-name"),
    "bad_param": ({".render-row >> nth=1 >> [data-param=photons_per_pass]": "0"}, "renders[1].params.photons_per_pass",
                  '.render-row:nth-child(2) [data-param="photons_per_pass"]'),
}


@pytest.mark.parametrize("case", list(FORM_CASES))
def test_a_rejected_form_marks_the_control_the_error_names(case, cluster, page):
    edits, field, control = FORM_CASES[case]
    open_viewer(page, cluster)
    page.select_option("#scene-source", "cornell")
    page.fill("#width", "16")
    page.fill("#height", "16")
    page.locator(".render-row >> nth=1 >> details").evaluate("d => d.open = true")
    for selector, value in edits.items():
        page.fill(selector, value)
    answer = submit_form(page)
    assert_shown_as_the_service_said(page, answer, field, control)
    # Editing the marked control takes the mark away.
    page.locator(control).fill("8")
    assert page.locator("#job-form .invalid").count() == 0
    page.screenshot(path=artifact(f"bad-form-{case}.png"), full_page=True)


def test_an_ambiguous_mesh_in_a_zip_is_named_before_anything_is_sent(cluster, page, tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("a/glass_blob.obj", TRIANGLE_OBJ)
        z.writestr("b/glass_blob.obj", TRIANGLE_OBJ)
    (tmp_path / "two.zip").write_bytes(buf.getvalue())
    upload_form(page, cluster, SCENES / "glass.json", [tmp_path / "two.zip"])
    requests = []
    page.on("request", lambda r: requests.append(r) if r.method == "POST" else None)
    page.click("#submit")
    box = page.locator("#submit-error")
    box.wait_for(state="visible")
    assert box.get_attribute("data-field") == "scene.shapes[2].mesh.file"
    assert "a/glass_blob.obj, b/glass_blob.obj" in box.text_content()
    assert page.locator("#mesh-files").get_attribute("aria-invalid") == "true"
    assert requests == [], "nothing is submitted"
