"""The solid participant behind a launched ZeroMQ service (sphfsi.coupler.remote.RemoteParticipant) gives the
in-process participant's numbers, call for call; a coupler of another protocol version or expecting another kind
is refused. Both are driven through the same sequence once (module fixture), each test compares one answer."""
import re

import numpy as np
import pytest

from sphfsi.core.case import CaseError
from sphfsi.core.protocol import wire
from sphfsi.core.protocol.contract import offers
from sphfsi.coupler.remote import Channel, RemoteError, RemoteParticipant
from sphfsi.solid_service.participant import SolidParticipant
from support.services import PLATE


def _assert_same(a, b, path="result"):
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, path
        assert np.array_equal(a, b), path
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def calls(solid_service, plate):
    """The in-process and the remote solid driven through the same calls; what each answered, by step."""
    case, raw = plate
    local = SolidParticipant(case, PLATE)
    got = {}
    with RemoteParticipant(solid_service.endpoint, "solid", raw, PLATE, process=solid_service.process,
                           secure=solid_service.secure) as remote:
        got["kind"], got["service_pid"] = remote.kind, remote.service_pid
        got["initialise"] = local.initialise(), remote.initialise()
        got["offers"] = {op: (offers(local, op), offers(remote, op))
                         for op in ("status", "step_records", "interface_size", "set_interface_kinematics")}
        got["probe_columns"] = local.probe_columns(), remote.probe_columns()
        got["probes at 0"] = np.asarray(local.probe_values()), np.asarray(remote.probe_values())

        got["advance"] = local.advance(0.004), remote.advance(0.004)
        got["probes at 0.004"] = np.asarray(local.probe_values()), np.asarray(remote.probe_values())
        got["output_fields"] = local.output_fields(), remote.output_fields()
        got["diagnostics"] = local.diagnostics(), remote.diagnostics()
        got["interface_kinematics"] = list(local.interface_kinematics()), list(remote.interface_kinematics())
        n = got["interface_kinematics"][1][0].shape[0]
        remote.set_interface_loads(np.zeros((n, 2)))
        local.set_interface_loads(np.zeros((got["interface_kinematics"][0][0].shape[0], 2)))

        # save / restore: re-advancing from the saved state gives the same values
        remote.save()
        local.save()
        remote.advance(0.008)
        first = np.asarray(remote.probe_values()), remote.output_fields()
        remote.restore()
        got["restored probes"] = np.asarray(remote.probe_values())
        remote.advance(0.008)
        got["re-advanced"] = first, (np.asarray(remote.probe_values()), remote.output_fields())
        local.advance(0.008)
        got["probes at 0.008"] = np.asarray(local.probe_values()), first[0]

        # two advances and the kinematics at each in one round trip, as advance() and interface_kinematics() give
        # them; the last kinematics are then answered without a round trip
        before = remote.transport_stats()["requests"]
        through = (0.0085, 0.009)
        got["advance_through"] = ([(local.advance(t), local.interface_kinematics()) for t in through],
                                  remote.advance_through(through))
        got["advance_through requests"] = remote.transport_stats()["requests"] - before
        got["kinematics after advance_through"] = local.interface_kinematics(), remote.interface_kinematics()
        got["requests after the kinematics"] = remote.transport_stats()["requests"] - before

        # answers the coupler says it will read once the solid reaches an instant come with the advance that
        # reaches it, once; an advance short of it brings none
        remote.expect_after_advance(0.0095, ("probe_values", "output_fields", "get_state", "set_interface_loads",
                                             "no_such_operation"))
        before = remote.transport_stats()["requests"]
        local.advance(0.0092)
        remote.advance(0.0092)
        got["expected, before the instant"] = np.asarray(local.probe_values()), np.asarray(remote.probe_values())
        got["expected, requests before the instant"] = remote.transport_stats()["requests"] - before
        before = remote.transport_stats()["requests"]
        local.advance(0.0095)
        remote.advance(0.0095)
        got["expected, at the instant"] = np.asarray(local.probe_values()), np.asarray(remote.probe_values())
        got["expected fields, at the instant"] = local.output_fields(), remote.output_fields()   # a frame's
        got["expected state, at the instant"] = local.get_state(), remote.get_state()            # a checkpoint's
        got["expected, requests at the instant"] = remote.transport_stats()["requests"] - before
        got["expected, read again"] = np.asarray(local.probe_values()), np.asarray(remote.probe_values())
        got["expected, requests read again"] = remote.transport_stats()["requests"] - before

        # a sampled advance (a scene without coupling) brings them with its last batch; the probe values come
        # with every instant anyway
        remote.expect_after_advance(0.0098, ("probe_values", "output_fields"))
        before = remote.transport_stats()["requests"]
        local_rows = [(local.advance(t), local.probe_values()) for t in (0.0097, 0.0098)]
        sampled, failure = remote.advance_sampled([0.0097, 0.0098])
        got["sampled, fields"] = local.output_fields(), remote.output_fields()
        got["sampled, requests"] = remote.transport_stats()["requests"] - before
        got["sampled, rows"] = local_rows, [tuple(row) for row in sampled]
        got["sampled, failure"] = failure

        # ValueError in the participant -> bad input; the held-back setter is reported by the request it went with
        remote.set_interface_loads(np.ones((n + 3, 2)))
        try:
            remote.advance(0.01)
            got["bad loads"] = None
        except Exception as e:     # noqa: BLE001  (the test says which it must be)
            got["bad loads"] = e
        got["setter calls"] = remote.transport_stats()["by_operation"]["set_interface_loads"]["calls"]
        got["advance after the error"] = remote.advance(0.01)

    return got


def test_remote_reports_its_kind_and_its_service_process(calls, solid_service):
    assert calls["kind"] == "solid" and calls["service_pid"] == solid_service.process.pid


def test_remote_initialise_answers_as_in_process(calls):
    _assert_same(*calls["initialise"])


def test_remote_offers_the_optional_operations_the_participant_offers(calls):
    for op, (local, remote) in calls["offers"].items():
        assert remote == local, op


def test_remote_probe_columns_are_the_participants(calls):
    local, remote = calls["probe_columns"]
    assert remote == local == ["tip_x", "tip_y", "energy_solid_kinetic", "energy_solid_strain",
                               "energy_solid_potential", "energy_solid_interface_work"]


def test_remote_initial_probe_values_are_the_participants(calls):
    _assert_same(*calls["probes at 0"])


def test_remote_advance_answers_as_in_process(calls):
    _assert_same(*calls["advance"])


def test_remote_probe_values_after_advancing_are_the_participants(calls):
    local, remote = calls["probes at 0.004"]
    assert remote[1] != 0.0  # the plate has moved
    _assert_same(local, remote)


def test_remote_output_fields_are_the_participants(calls):
    _assert_same(*calls["output_fields"])


def test_remote_diagnostics_are_the_participants(calls):
    _assert_same(*calls["diagnostics"])


def test_remote_interface_kinematics_are_the_participants(calls):
    _assert_same(*calls["interface_kinematics"])


def test_remote_restore_returns_to_the_saved_state(calls):
    _assert_same(calls["probes at 0.004"][1], calls["restored probes"])


def test_remote_advance_after_restore_repeats_probes_and_fields(calls):
    (first_probes, first_fields), (again_probes, again_fields) = calls["re-advanced"]
    _assert_same(first_probes, again_probes)
    _assert_same(first_fields, again_fields)


def test_remote_advance_from_the_saved_state_is_the_in_process_one(calls):
    _assert_same(*calls["probes at 0.008"])


def test_remote_advance_through_answers_as_the_advances_and_kinematics_in_process(calls):
    _assert_same(*calls["advance_through"])
    _assert_same(*calls["kinematics after advance_through"])


def test_remote_advance_through_is_one_round_trip_and_brings_the_last_kinematics(calls):
    assert calls["advance_through requests"] == 1 and calls["requests after the kinematics"] == 1


def test_value_error_in_the_participant_is_bad_input_reported_with_the_held_back_setter(calls):
    error = calls["bad loads"]
    assert isinstance(error, CaseError) and re.search("interface", str(error)), repr(error)
    assert calls["setter calls"] >= 1


def test_remote_still_serves_after_the_participants_error(calls):
    assert calls["advance after the error"]["solid_steps"] > 0


def test_expected_answers_come_with_the_advance_reaching_their_instant(calls):
    assert calls["expected, requests before the instant"] == 2       # its advance and its probe read
    _assert_same(*calls["expected, before the instant"])
    assert calls["expected, requests at the instant"] == 1           # the advance alone, with the three answers
    _assert_same(*calls["expected, at the instant"])
    _assert_same(*calls["expected fields, at the instant"])
    _assert_same(*calls["expected state, at the instant"])
    assert calls["expected, requests read again"] == 2               # given once: read again, asked again
    _assert_same(*calls["expected, read again"])


def test_service_refuses_a_handshake_of_another_protocol_version(solid_service):
    reply = Channel(solid_service.endpoint, secure=solid_service.secure).request("handshake", protocol=99)
    assert not reply.ok and reply.error["code"] == wire.VERSION_MISMATCH and "99" in reply.error["message"]


def test_coupler_of_another_protocol_version_gets_one_clear_error(solid_service, plate, monkeypatch):
    monkeypatch.setattr(wire, "PROTOCOL_VERSION", wire.PROTOCOL_VERSION + 1)  # this coupler speaks another one
    with pytest.raises(RemoteError) as e:
        RemoteParticipant(solid_service.endpoint, "solid", plate[1], PLATE, timeout=10, secure=solid_service.secure)
    assert e.value.code == wire.VERSION_MISMATCH
    assert solid_service.endpoint in str(e.value) and "protocol version" in str(e.value)


def test_wrong_kind_is_refused(solid_service, plate):
    with pytest.raises(RemoteError, match="serves a 'solid' participant, expected 'fluid'"):
        RemoteParticipant(solid_service.endpoint, "fluid", plate[1], PLATE, timeout=10, secure=solid_service.secure)


def test_a_sampled_advance_brings_the_expected_answers_with_its_last_batch(calls):
    assert calls["sampled, failure"] is None
    _assert_same(*calls["sampled, rows"])
    _assert_same(*calls["sampled, fields"])
    assert calls["sampled, requests"] == 1     # the two instants and the frame's fields in one round trip
