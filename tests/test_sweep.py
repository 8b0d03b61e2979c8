"""Sweeps: grids, seeded random samples and bisection; failures recorded, resume, bad input."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys

import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.sweep import load_sweep, run_sweep


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(out):
    with (out / "results.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_grid_runs_every_variant_and_records_a_failure(tmp_path):
    path = write(tmp_path, 'base = "biped_stand"\nset = ["duration=0.3"]\n'
                 '[grid]\nseed = [0, 1]\n"gait.kind" = ["stand", "trot"]\n')  # fmt: skip
    out = tmp_path / "out"
    summary = run_sweep(load_sweep(path), out, workers=2)
    table = rows(out)
    assert [r["variant"] for r in table] == ["0000", "0001", "0002", "0003"]
    assert [(r["seed"], r["gait.kind"]) for r in table] == [
        ("0", "stand"), ("0", "trot"), ("1", "stand"), ("1", "trot")
    ]  # fmt: skip
    for r in table:
        if r["gait.kind"] == "trot":  # not available on the biped: an error, the rest ran
            assert r["status"] == "error" and "gait.kind" in r["error"]
        else:
            assert r["status"] == "ok" and r["error"] == "" and float(r["distance"]) >= 0
            assert (out / "variants" / r["variant"] / "timeseries.npz").is_file()
    assert summary["variants"] == 4 and summary["errors"] == 2


SEEDS = 'base = "biped_stand"\nset = ["duration=0.3"]\n[grid]\nseed = [0, 1]\n'


@pytest.fixture(scope="module")
def seeds_sweep(tmp_path_factory):
    """The two-seed sweep run once by the local backend: the resume test continues a copy of
    it and the Ray backend's results are compared with it. Returns (sweep file, its output)."""
    tmp = tmp_path_factory.mktemp("seeds")
    path = write(tmp, SEEDS)
    run_sweep(load_sweep(path), tmp / "local", workers=2)
    return path, tmp / "local"


def test_resume_skips_finished_variants(tmp_path, seeds_sweep):
    path, local = seeds_sweep
    out = tmp_path / "out"
    shutil.copytree(local, out)  # a finished sweep (copy2 keeps the files' mtimes)
    assert [r["status"] for r in rows(out)] == ["ok", "ok"]
    stamp = (out / "variants" / "0000" / "variant.json").stat().st_mtime_ns
    (out / "variants" / "0001" / "variant.json").unlink()  # as if it had not finished
    run_sweep(load_sweep(path), out, resume=True)
    assert (out / "variants" / "0000" / "variant.json").stat().st_mtime_ns == stamp
    assert (out / "variants" / "0001" / "variant.json").is_file()
    assert [r["status"] for r in rows(out)] == ["ok", "ok"]


def test_random_samples_are_seeded_and_in_range(tmp_path):
    text = ('base = "biped_stand"\n[random]\nsamples = 5\nseed = 3\n'
            '[random.ranges]\n"gait.step_length" = [0.1, 0.2]\n')  # fmt: skip
    a = load_sweep(write(tmp_path, text)).variants
    b = load_sweep(write(tmp_path, text, "t.toml")).variants
    assert a == b and len(a) == 5
    assert all(0.1 <= v["gait.step_length"] <= 0.2 for v in a)


def test_bisection_finds_a_known_threshold(tmp_path):
    # the run passes iff criteria.min_base_height ≤ its measured minimum base height, so the
    # bisection must bracket that measured value
    write(tmp_path, 'robot = "biped"\nduration = 0.3\n[criteria]\nmin_base_height = 0.5\n',
          "stand.toml")  # fmt: skip
    path = write(tmp_path, 'base = "stand.toml"\n'
                 '[bisect]\nkey = "criteria.min_base_height"\nlow = 1.0\nhigh = 1.2\n'
                 "iterations = 3\n")  # fmt: skip
    out = tmp_path / "out"
    summary = run_sweep(load_sweep(path), out, workers=2)
    first = json.loads((out / "variants" / "0000" / "summary.json").read_text())
    measured = first["metrics"]["min_base_height"]
    assert summary["largest_passing"] <= measured < summary["smallest_failing"]
    # 3 rounds of 2 interior points: the bracket shrinks by 3³
    assert summary["smallest_failing"] - summary["largest_passing"] <= 0.2 / 27 + 1e-12


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('base = "biped_stand"\n[grid]\nseed = [0]\nbogus = 1\n', "bogus"),
        ('base = "biped_stand"\n[grid]\nseed = [-1]\n', "seed"),
        ('base = "biped_stand"\n[grid]\n"gait.stepp" = [0.1]\n', "gait.stepp"),
        ('base = "biped_stand"\n', "exactly one of"),
        ('[grid]\nseed = [0]\n', "base"),
        ('base = "biped_stand"\n[random]\nsamples = 2\n[random.ranges]\nseed = [3, 1]\n',
         "random.ranges.seed"),
        ("not toml [", "not a TOML file"),
    ],
)  # fmt: skip
def test_bad_sweep_files_name_the_key(tmp_path, text, fragment):
    with pytest.raises(ScenarioError, match=r"s\.toml") as info:
        load_sweep(write(tmp_path, text))
    assert fragment in str(info.value)


def test_cli_sweep_exit_codes(tmp_path):
    bad = write(tmp_path, 'base = "biped_stand"\n[grid]\nseed = [-1]\n')
    proc = subprocess.run([sys.executable, "-m", "zmpwalk", "sweep", str(bad)],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 2 and "seed" in proc.stderr and len(proc.stderr.splitlines()) == 1
    good = write(tmp_path, 'base = "biped_stand"\nset = ["duration=0.3"]\n[grid]\nseed = [0]\n',
                 "g.toml")  # fmt: skip
    out = tmp_path / "o"
    proc = subprocess.run(
        [sys.executable, "-m", "zmpwalk", "sweep", str(good), "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "1 variants" in proc.stdout and (out / "results.csv").is_file()


def test_ray_backend_gives_the_local_results(tmp_path, seeds_sweep):
    pytest.importorskip("ray", reason="the test extra installs Ray")  # CI has it
    path, local_out = seeds_sweep
    run_sweep(load_sweep(path), tmp_path / "ray", workers=2, backend="ray")
    local, remote = rows(local_out), rows(tmp_path / "ray")
    skip = {"wall_time", "realtime_factor", "solver_time_median", "solver_time_p99"}
    for a, b in zip(local, remote, strict=True):
        assert {k: v for k, v in a.items() if k not in skip} == {
            k: v for k, v in b.items() if k not in skip
        }


def test_ray_backend_joins_an_existing_cluster(tmp_path):
    pytest.importorskip("ray", reason="the test extra installs Ray")
    ray_cli = str(__import__("pathlib").Path(sys.executable).parent / "ray")
    port = "6391"
    start = subprocess.run(
        [ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert start.returncode == 0, start.stderr
    try:
        path = write(tmp_path, 'base = "biped_stand"\nset = ["duration=0.3"]\n[grid]\nseed = [0]\n')
        summary = run_sweep(load_sweep(path), tmp_path / "o", backend="ray",
                            address=f"127.0.0.1:{port}")  # fmt: skip
        assert summary["variants"] == 1 and summary["errors"] == 0
        assert rows(tmp_path / "o")[0]["status"] == "ok"
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120, check=False)


def test_bundled_study_is_a_sweep_checked_as_one():
    from zmpwalk.scenario import is_sweep_file, list_bundled_scenarios, list_bundled_sweeps

    studies = [p.name for p in list_bundled_sweeps()]
    assert "sole_sweep.toml" in studies and "sole_sweep" not in list_bundled_scenarios()
    (path,) = [p for p in list_bundled_sweeps() if p.name == "sole_sweep.toml"]
    assert is_sweep_file(path)
    spec = load_sweep(path)  # every variant validated against the scenario schema
    assert len(spec.variants) >= 6
    proc = subprocess.run([sys.executable, "-m", "zmpwalk", "check", str(path)],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("ok ")
