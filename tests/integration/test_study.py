"""`sphfsi study`: the oscillating plate over resolutions on an embedded LocalCluster of 2 workers (with one point
that goes unstable and one the geometry refuses), and a point run on an existing Dask scheduler, whose run
directory comes back."""
import csv
import json

import pytest

from support.cli import sphfsi
from support.paths import PLATE

SHORT = ["--set", "case.end_time=0.15"]   # past the tip's first zero crossing: a period to measure


def _rows(out):
    with open(out / "study.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "plate"
    result = sphfsi("study", PLATE, "--vary", "numerics.dx=0.005,0.0025", "--points", "numerics.dx=0.005;solid.initial_velocity.vf=3.0",
                    "--points", "numerics.dx=0.01", *SHORT, "--workers", "2", "--out", out, timeout=900)
    return out, result


@pytest.fixture(scope="module")
def rows(study):
    return {r["point"]: r for r in _rows(study[0])}


def test_study_exits_0_and_says_how_many_points_completed(study):
    _, result = study
    assert result.returncode == 0, result.stderr
    assert "2 of 4 points completed" in result.stdout


def test_progress_counts_the_points_with_an_estimate_of_the_time_left(study):
    progress = [ln for ln in study[1].stderr.splitlines() if "points done" in ln]
    assert len(progress) == 4 and "4 / 4 points done" in progress[-1] and "left" in progress[-1]


def test_csv_columns_are_named_after_the_keys_and_the_metrics(study):
    with open(study[0] / "study.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[:3] == ["point", "numerics.dx", "solid.initial_velocity.vf"]
    assert {"status", "wall_time_s", "steps", "solid_particles", "period_error", "amplitude_error"} <= set(header)


def test_each_point_is_a_normal_run_directory(study, rows):
    for name in ("run.json", "probes.csv", "result.h5", "validation.json", "plate_tip.png"):
        assert (study[0] / rows["1"]["run_dir"] / name).is_file(), name


def test_a_points_errors_are_its_own_runs_validation(study, rows):
    validation = json.loads((study[0] / rows["1"]["run_dir"] / "validation.json").read_text())
    assert float(rows["1"]["period_error"]) == pytest.approx(validation["error_percent"]["period"] / 100.0,
                                                             rel=1e-12)


def test_the_finer_plate_has_the_smaller_period_error(rows):
    assert rows["0"]["numerics.dx"] == "0.005" and rows["1"]["numerics.dx"] == "0.0025"
    assert abs(float(rows["1"]["period_error"])) < abs(float(rows["0"]["period_error"]))


def test_an_unstable_point_is_a_failed_row_and_the_study_goes_on(study, rows):
    # stopped by the energy guard, which sees it before the solid's own guard would
    assert rows["2"]["status"] == "failed" and "the run is unstable" in rows["2"]["message"]
    assert "from the solid's own steps" in rows["2"]["message"]
    assert json.loads((study[0] / rows["2"]["run_dir"] / "run.json").read_text())["status"] == "failed"


def test_a_point_the_geometry_refuses_is_a_bad_input_row_naming_it(rows):
    assert rows["3"]["status"] == "bad_input" and "dx = 0.01 m" in rows["3"]["message"]
    assert rows["3"]["wall_time_s"] == ""


def test_points_ran_on_both_workers(rows):
    workers = {rows[i]["worker"] for i in ("0", "1", "2")}
    assert len(workers) == 2


def test_pareto_plot_is_written(study):
    assert (study[0] / "pareto.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_markdown_lists_the_pareto_optimal_points(study):
    text = (study[0] / "study.md").read_text()
    pareto = text.split("## Pareto-optimal points")[1]
    assert "- 0: dx=0.005" in pareto and "- 1: dx=0.0025" in pareto


def test_markdown_lists_why_points_did_not_complete(study):
    text = (study[0] / "study.md").read_text()
    assert "- 2 (dx=0.005, vf=3.0): failed: the mechanical energy rose by" in text


def test_nothing_valid_to_run_is_bad_input_with_exit_2(tmp_path):
    result = sphfsi("study", PLATE, "--vary", "numerics.dx=-1,0", "--out", tmp_path / "s")
    assert result.returncode == 2 and "numerics.dx = -1" in result.stderr
    assert not (tmp_path / "s").exists()


def test_malformed_vary_is_bad_input_with_exit_2(tmp_path):
    result = sphfsi("study", PLATE, "--vary", "numerics.dx", "--out", tmp_path / "s")
    assert result.returncode == 2 and "--vary 'numerics.dx': expected key.path=value1,value2" in result.stderr


@pytest.fixture(scope="module")
def remote_study(tmp_path_factory):
    """A one-point study sent to a Dask scheduler this test started (a LocalCluster of one worker)."""
    from distributed import LocalCluster
    out = tmp_path_factory.mktemp("remote") / "plate"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = sphfsi("study", PLATE, "--vary", "numerics.dx=0.005", *SHORT, "--scheduler",
                        cluster.scheduler_address, "--out", out, "--quiet", timeout=900)
    return out, result


def test_a_study_runs_on_an_existing_scheduler(remote_study):
    out, result = remote_study
    assert result.returncode == 0, result.stderr
    assert _rows(out)[0]["status"] == "completed"


def test_a_remote_points_run_directory_comes_back(remote_study):
    out, _ = remote_study
    run_dir = out / _rows(out)[0]["run_dir"]
    assert json.loads((run_dir / "run.json").read_text())["status"] == "completed"
    assert (run_dir / "validation.json").is_file()


def test_an_unreachable_scheduler_is_bad_input_with_exit_2(tmp_path):
    from sphfsi.coupler.launcher import free_loopback_port
    result = sphfsi("study", PLATE, "--vary", "numerics.dx=0.005", "--scheduler",
                    f"tcp://127.0.0.1:{free_loopback_port()}", "--scheduler-timeout", "1", "--out", tmp_path / "s",
                    timeout=120)
    assert result.returncode == 2 and "no Dask scheduler answers there" in result.stderr
    assert "1s" in result.stderr or "1 s" in result.stderr, result.stderr   # the wait it was given


@pytest.mark.parametrize("wait", ["0", "-1", "nan"])
def test_a_scheduler_timeout_that_is_no_wait_is_bad_input(tmp_path, wait):
    result = sphfsi("study", PLATE, "--vary", "numerics.dx=0.005", "--scheduler", "tcp://127.0.0.1:1",
                    "--scheduler-timeout", wait, "--out", tmp_path / "s", timeout=120)
    assert result.returncode == 2 and "--scheduler-timeout" in result.stderr and len(
        result.stderr.strip().splitlines()) == 1, result.stderr
