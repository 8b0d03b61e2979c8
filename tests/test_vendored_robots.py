"""The vendored published models (assets/robots/NAME/) are the published files, unedited: every
file matches its recorded SHA-256 and no file is there that the manifest does not list."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

ROBOTS = Path(__file__).resolve().parent.parent / "assets" / "robots"
FOLDERS = ("unitree_go2", "berkeley_humanoid", "booster_t1")
OWN = {"SHA256SUMS", "PROVENANCE.md"}  # written by the project, not vendored


def manifest(folder: Path) -> dict[str, str]:
    rows = {}
    for line in (folder / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split("  ", 1)
        rows[name] = digest
    return rows


@pytest.mark.parametrize("name", FOLDERS)
def test_every_vendored_file_matches_its_recorded_hash(name):
    folder = ROBOTS / name
    recorded = manifest(folder)
    present = {
        str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file() and p.name not in OWN
    }
    assert present == set(recorded), "a file is missing from the folder or from SHA256SUMS"
    for rel, digest in recorded.items():
        assert hashlib.sha256((folder / rel).read_bytes()).hexdigest() == digest, rel


@pytest.mark.parametrize("name", FOLDERS)
def test_each_folder_keeps_its_licence_and_provenance(name):
    folder = ROBOTS / name
    assert "LICENSE" in manifest(folder)
    provenance = (folder / "PROVENANCE.md").read_text()
    assert "@ `" in provenance  # the source repository's commit

