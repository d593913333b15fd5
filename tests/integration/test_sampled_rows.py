"""A scene without coupling asks its service for many probe rows in one round trip (an advance and a probe
reading per instant, up to 32 instants per batch, up to the next frame or checkpoint): the same rows as in
process, bit for bit, whether the run finishes or its solid blows up in the middle of a batch."""
import json

import pytest

from support.cli import sets, sphfsi
from support.paths import PLATE

PLATE_RUN = ("numerics.dx=0.005", "case.end_time=0.05")
# vf = 1 m/s blows the coarse plate up at t = 0.0075 s: 75 probe rows, the failure inside the third batch
# the solid's own guard (det F <= 0) is what is tested here: the energy guard, which would stop it earlier, is
# set aside
BLOWS_UP = ("numerics.dx=0.005", "case.end_time=0.2", "solid.initial_velocity.vf=1.0", "case.energy_tolerance=100")


def _both(base, settings) -> dict:
    """transport -> (result, probes.csv bytes, run.json) of the plate run with `settings` in process and over
    ZeroMQ."""
    runs = {}
    for transport in ("inprocess", "zmq"):
        out = base / transport
        result = sphfsi("run", PLATE, "--out", out, "--quiet", "--transport", transport, *sets(*settings),
                        timeout=600)
        runs[transport] = result, (out / "probes.csv").read_bytes(), json.loads((out / "run.json").read_text())
    return runs


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    return _both(tmp_path_factory.mktemp("sampled"), PLATE_RUN)


def _same_rows(runs, exit_status):
    """Both runs ended with `exit_status` and wrote the same probes.csv, byte for byte: (rows, ZeroMQ run.json)."""
    (local, local_rows, _), (remote, remote_rows, run) = runs["inprocess"], runs["zmq"]
    assert local.returncode == exit_status and remote.returncode == exit_status, remote.stderr
    assert remote_rows == local_rows
    return local_rows, run


def test_probe_rows_over_zeromq_are_the_in_process_ones(finished):
    _same_rows(finished, 0)


def test_probe_rows_cost_a_thirty_second_of_a_round_trip(finished):
    _, rows, run = finished["zmq"]
    n_rows = len(rows.splitlines()) - 1                       # 501 rows at 1e-4 s
    costs = run["transport_costs"]["solid"]
    assert costs["by_operation"]["advance"]["calls"] == n_rows - 1
    frames, checkpoints = 6, run["checkpoints"]["written"]
    # a batch per 32 rows, or fewer up to a frame or checkpoint (each also a request of its own: the frame's
    # fields, the checkpoint's state), and handshake, initialise, columns, the first row, diagnostics: 51 here,
    # where a round trip per advance and per row would be 1 000 more
    assert costs["requests"] <= n_rows // 32 + 2 * (frames + checkpoints) + 5, costs


@pytest.fixture(scope="module")
def blown_up(tmp_path_factory):
    return _both(tmp_path_factory.mktemp("blown"), BLOWS_UP)


def test_a_failure_inside_a_batch_keeps_the_rows_before_it(blown_up):
    rows, run = _same_rows(blown_up, 3)
    assert run["status"] == "failed" and "solid unstable" in run["message"]
    assert len(rows.splitlines()) > 2 * 32 + 2     # past two whole batches
