"""Layers flow one way: a check that fails on an include that runs upward.

Renderer folders, lowest first. A file may include its own folder, the public
headers (include/snell), generated protobuf headers and the folders listed
for it; nothing else of the renderer. Only renderer/src/embree includes Embree.
"""
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "renderer" / "src"

# folder -> the renderer folders below it that it may include
ALLOWED = {
    "core": set(),
    "embree": {"core"},
    "schema": {"core"},
    "materials": {"core"},
    "film": {"core"},
    "scene": {"core", "embree", "schema", "materials"},
    "integrators": {"core", "embree", "schema", "materials", "film", "scene"},
    "io": {"core", "film"},
}
INCLUDE = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]', re.M)


def includes(path: Path) -> list[tuple[str, str]]:
    return INCLUDE.findall(path.read_text())


def sources(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.suffix in (".h", ".cpp"))


def test_every_folder_is_placed():
    folders = {p.name for p in SRC.iterdir() if p.is_dir()}
    assert folders == set(ALLOWED), f"renderer/src folders not in the layer table: {folders ^ set(ALLOWED)}"


def upward_includes(src: Path) -> list[str]:
    bad = []
    for path in sources(src):
        folder = path.relative_to(src).parts[0]
        for _kind, name in includes(path):
            top = name.split("/")[0]
            if top in ALLOWED and top != folder and top not in ALLOWED.get(folder, set()):
                bad.append(f"{path.relative_to(src)} includes {name} ({folder} is below {top})")
    return bad


def test_renderer_includes_run_downward():
    bad = upward_includes(SRC)
    assert not bad, "\n".join(bad)


def test_only_the_embree_folder_includes_embree():
    roots = [REPO / "renderer", REPO / "service", REPO / "tests"]
    bad = [f"{p.relative_to(REPO)}: {name}" for root in roots for p in sources(root)
           for _kind, name in includes(p) if name.startswith("embree3/")
           and SRC / "embree" not in p.parents and "bench" not in p.parts]
    assert not bad, "Embree included outside renderer/src/embree:\n" + "\n".join(bad)


def test_public_headers_include_only_public_headers():
    public = REPO / "renderer" / "include" / "snell"
    bad = [f"{p.name}: {name}" for p in sources(public) for _kind, name in includes(p)
           if name.split("/")[0] in ALLOWED]
    assert not bad, "\n".join(bad)


def test_the_check_sees_an_upward_include(tmp_path):
    """The rule itself can fail: a core file including scene is reported, a scene file including core is not."""
    (tmp_path / "core").mkdir()
    (tmp_path / "scene").mkdir()
    (tmp_path / "core" / "math.h").write_text('#include "scene/scene.h"\n')
    (tmp_path / "scene" / "scene.h").write_text('#include "core/math.h"\n#include <vector>\n')
    assert upward_includes(tmp_path) == ["core/math.h includes scene/scene.h (core is below scene)"]
