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


# --- the coordinator (Python) -------------------------------------------------------------------------

SERVICE = REPO / "service" / "coordinator" / "snell_service"
# package -> the snell_service modules and packages it may import; queue/ sits below
# the HTTP API, job_request, exr, views and main, which all build on it.
PY_ALLOWED = {"queue": {"queue", "core", "proto", "errors"}}


def python_imports(path: Path, package_root: Path) -> list[str]:
    """The snell_service modules a file imports (first component below snell_service)."""
    import ast
    tree = ast.parse(path.read_text())
    here = path.relative_to(package_root).parts[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[:len(here) - node.level + 1])
                parts = base + (node.module.split(".") if node.module else [])
                names = [parts] if node.module else [base + [a.name] for a in node.names]
            elif node.module and node.module.split(".")[0] == package_root.name:
                names = [node.module.split(".")[1:]]
            else:
                continue
            out += [n[0] for n in names if n]
        elif isinstance(node, ast.Import):
            out += [a.name.split(".")[1] for a in node.names if a.name.split(".")[0] == package_root.name
                    and "." in a.name]
    return out


def upward_python_imports(package_root: Path) -> list[str]:
    bad = []
    for package, allowed in PY_ALLOWED.items():
        for path in sorted((package_root / package).rglob("*.py")):
            for top in python_imports(path, package_root):
                if top.removesuffix(".py") not in allowed:
                    bad.append(f"{path.relative_to(package_root)} imports {top} ({package} is below it)")
    return bad


def test_the_queue_imports_nothing_above_it():
    bad = upward_python_imports(SERVICE)
    assert not bad, "\n".join(bad)


def test_the_python_check_sees_an_upward_import(tmp_path):
    root = tmp_path / "snell_service"
    (root / "queue").mkdir(parents=True)
    (root / "queue" / "a.py").write_text("from ..job_request import JobSpec\nfrom . import keys\n"
                                         "from ..core.config import Settings\nimport snell_service.views\n")
    assert upward_python_imports(root) == ["queue/a.py imports job_request (queue is below it)",
                                           "queue/a.py imports views (queue is below it)"]
