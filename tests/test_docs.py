"""The documentation's generated parts are what their scripts generate, and it reads for users."""

import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))

import docgen  # noqa: E402
import gen_scenario_docs  # noqa: E402
from zmpwalk.scenario import is_sweep_file  # noqa: E402

DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def test_scenarios_md_is_the_generators_output():
    current = (REPO / "docs" / "scenarios.md").read_text()
    assert gen_scenario_docs.render(current) == current, (
        "docs/scenarios.md is out of date: run python scripts/gen_scenario_docs.py"
    )


def test_every_bundled_scenario_has_a_row():
    table = docgen.section((REPO / "docs" / "scenarios.md").read_text(), "GENERATED SCENARIO TABLE")
    for path in (REPO / "scenarios").glob("*.toml"):
        if is_sweep_file(path):  # studies are not scenarios
            continue
        assert f"| `{path.stem}` |" in table, path.name


def test_replace_section_keeps_the_prose_and_refuses_missing_markers():
    text = "intro\n<!-- BEGIN T -->\nold\n<!-- END T -->\noutro\n"
    assert docgen.replace_section(text, "T", "new\n") == (
        "intro\n<!-- BEGIN T -->\nnew\n<!-- END T -->\noutro\n"
    )
    with pytest.raises(KeyError, match="no section 'U'"):
        docgen.replace_section(text, "U", "x\n")


def test_generated_sections_of_every_script_exist():
    performance = (REPO / "docs" / "performance.md").read_text()
    for name in ("bench_solvers", "bench_loop:biped_walk", "bench_loop:quadruped_trot"):
        docgen.section(performance, name)
    reproductions = (REPO / "docs" / "reproductions.md").read_text()
    assert re.search(r"<!-- BEGIN reproduce:vdp -->", reproductions)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_docs_speak_to_users(path):
    text = path.read_text()
    # Tracker numbers, history and paths outside the repository mean nothing to a user.
    banned = (
        r"\bissues? #?[0-9]|previous (version|session)|the issue|this VM|\.\./shared"
        r"|DESIGN\.md|session"
    )
    hits = [m.group(0) for m in re.finditer(banned, text, flags=re.IGNORECASE)]
    assert not hits, hits


def test_readme_fits_on_a_few_screens_and_starts_with_the_set_up():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    head = "\n".join(lines[:40])
    assert "pip install . && zmpwalk run biped_walk --out runs/biped_walk" in head
    assert 'pip install ".[test]" && python -m pytest -q -n 2' in head


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(path):
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text()):
        if "://" in target:
            continue
        assert (path.parent / target).exists(), f"{path.name}: {target}"
