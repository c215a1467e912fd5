"""One integrator descriptor: each integrator's facts (unit, pass-major, minimum
units for a target, the limit on its budget, its summary) are declared once, as
the `(integrator)` option of its field of scene.proto's Integrator oneof, and
everything else reads them. These tests fail when a fact is restated: the
service's values are compared with the descriptor, and the code is searched
for the literals a restatement would need."""
import re
import subprocess
from pathlib import Path
from typing import get_args

import pytest

from cluster import CLI_BIN
from snell_service.core import integrators
from snell_service.core.config import Settings
from snell_service.proto import scene_pb2
from snell_service.queue import records, schedule, store
from snell_service.schemas import IntegratorPublic, RenderCreate

REPO = Path(__file__).resolve().parents[2]
ONEOF = scene_pb2.Integrator.DESCRIPTOR.oneofs_by_name["kind"].fields
NAMES = [f.name for f in ONEOF]


def facts(name: str) -> scene_pb2.IntegratorFacts:
    return scene_pb2.Integrator.DESCRIPTOR.fields_by_name[name].GetOptions().Extensions[scene_pb2.integrator]


def test_every_integrator_declares_its_facts():
    for name in NAMES:
        f = facts(name)
        assert f.summary and f.unit and f.min_units_for_target >= 1 and f.default_units >= 1, name
        assert f"max_{f.unit}" in Settings.model_fields, f"{name}: no Settings.max_{f.unit} bounds its budget"


@pytest.mark.parametrize("name", NAMES)
def test_the_service_takes_each_fact_from_the_descriptor(name):
    f, s = facts(name), Settings()
    info = integrators.info(name)
    assert (info.unit, info.pass_major, info.min_units_for_target, info.summary) == (
        f.unit, f.pass_major, f.min_units_for_target, f.summary)
    render = records.Render(job_id="j", name="r", index=0, integrator=name, config=b"", budget_kind=f.unit,
                            budget_value=1, cap=1, tiles=1)
    assert store.max_units(render, s) == getattr(s, f"max_{f.unit}")
    assert store.builds_photon_maps(render) == f.pass_major
    assert (schedule.pass_cap(name, 16 * 16, 1 << 20) == 1) == f.pass_major
    assert info.params is type(getattr(scene_pb2.Integrator(), name))
    public = next(i for i in integrators.public() if i["name"] == name)
    assert public["budget"] == f.unit and public["pass_major"] == f.pass_major


def test_the_api_schema_is_built_from_the_descriptor():
    assert list(get_args(RenderCreate.model_fields["integrator"].annotation)) == NAMES
    units = list(dict.fromkeys(facts(n).unit for n in NAMES))
    assert [u for u in RenderCreate.model_fields if u in units] == units
    assert list(get_args(IntegratorPublic.model_fields["budget"].annotation)) == units
    assert schedule.FIXED == tuple(units)


@pytest.mark.needs_built(CLI_BIN)
def test_the_cli_reads_the_registry_and_the_descriptor():
    help_text = subprocess.run([str(CLI_BIN), "render", "--help"], capture_output=True, text=True, timeout=30).stdout
    for name in NAMES:
        assert f"{name}: {facts(name).summary} (budget in {facts(name).unit})" in help_text
    assert "one of " + ", ".join(NAMES) in help_text


# Literals that restate an integrator's facts: a comparison with a name, a map or a
# list keyed by names or units. Allowed only where each integrator is registered
# (registry.cpp), in the data that is per integrator by nature (presets.py), and
# in the bench page's simulated feed, whose renders are only named after integrators.
RESTATEMENTS = re.compile(r"""[=!]=\s*["'](?:pt|pm)["']|["'](?:pt|pm)["']\s*:\s*(?!\s*\{"budget")"""
                          r"""|\(\s*["']spp["']\s*,\s*["']passes["']|\[\s*["']spp["']\s*,\s*["']passes["']"""
                          r"""|Literal\[\s*["'](?:pt|spp)["']""")
ALLOWED = {"service/coordinator/snell_service/presets.py", "renderer/src/integrators/registry.cpp",
           "web/js/bench.js"}
SOURCES = [*REPO.glob("service/coordinator/snell_service/**/*.py"), *REPO.glob("renderer/src/**/*.cpp"),
           *REPO.glob("renderer/src/**/*.h"), *REPO.glob("renderer/cli/*.cpp"), *REPO.glob("renderer/python/*.cpp"),
           *REPO.glob("web/js/**/*.js")]


def restatements(paths) -> list[str]:
    found = []
    for path in paths:
        rel = str(path.relative_to(REPO))
        if rel in ALLOWED:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if RESTATEMENTS.search(line):
                found.append(f"{rel}:{n}: {line.strip()}")
    return found


def test_no_code_restates_an_integrators_facts():
    assert not restatements(SOURCES), "\n".join(restatements(SOURCES))


def test_the_search_finds_a_restatement(tmp_path):
    """The check itself can fail: each old restatement is caught."""
    old = tmp_path / "old.py"
    old.write_text('UNIT = {"pt": "spp", "pm": "passes"}\nif integrator != "pt":\nFIXED = ("spp", "passes")\n'
                   'Integrator = Literal["pt", "pm"]\nx = a.integrator == "pm" ? "passes" : "spp"\n')
    global REPO
    saved, REPO = REPO, tmp_path
    try:
        assert len(restatements([old])) == 5, restatements([old])
    finally:
        REPO = saved
