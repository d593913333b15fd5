"""Checkpoint files (core/output/checkpoint.py) and the coupler's part of a checkpoint: what is written is read
back exactly, a truncated or corrupt file is told apart with the reason, only the newest two are kept; an
acceleration or a scheme put back to a state goes on as the one it was taken from, to the last bit."""
import numpy as np
import pytest

from sphfsi.core.output import checkpoint as files
from sphfsi.core.protocol.contract import same_form
from sphfsi.coupler.acceleration import make_acceleration
from sphfsi.coupler.divergence import ForceAlternation

CONTENT = {"format": "test", "time": 0.1 + 0.2, "sequence": 3, "none": None, "flag": True, "blob": b"\x00\xff",
           "arrays": [np.arange(6, dtype=np.int8).reshape(3, 2), np.linspace(0, 1, 7)[::2],
                      np.zeros((0, 2)), np.array(2.5), np.array([True, False])],
           "nested": {"x": np.asfortranarray(np.random.default_rng(1).random((4, 3))), "word": "ok"}}


def _equal(a, b):
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, list) and len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def test_what_is_written_is_read_back_exactly(tmp_path):
    path, size = files.write(tmp_path, 3, CONTENT)
    assert path.name == "000003.ckpt" and path.stat().st_size == size
    assert _equal(CONTENT, files.read(path))


@pytest.mark.parametrize("damage, reason", [
    (lambda d: d[:-1], "truncated"), (lambda d: d[:30], "truncated: 30 bytes, shorter than the header"),
    (lambda d: d[:60] + bytes([d[60] ^ 1]) + d[61:], "corrupt: checksum mismatch"),
    (lambda d: b"NOTACKPT" + d[8:], "wrong magic"), (lambda d: d + b"\0", "beyond its end")])
def test_a_damaged_file_is_refused_with_the_reason(damage, reason):
    with pytest.raises(files.CheckpointError, match=reason):
        files.decode(damage(files.encode(CONTENT)))


def test_only_the_newest_two_are_kept_and_no_temporary_file_is_left(tmp_path):
    for k in range(4):
        files.write(tmp_path, k, {"k": k})
    assert [p.name for _, p in files.listed(tmp_path)] == ["000002.ckpt", "000003.ckpt"]
    assert not list(files.folder(tmp_path).glob(".*"))


def test_the_newest_good_one_is_taken_and_the_ones_passed_over_say_why(tmp_path):
    files.write(tmp_path, 0, {"k": 0})
    path, _ = files.write(tmp_path, 1, {"k": 1})
    path.write_bytes(path.read_bytes()[:-3])
    content, chosen, skipped = files.latest(tmp_path)
    assert content == {"k": 0} and chosen.name == "000000.ckpt"
    assert skipped == [(path, "truncated: 1 of 4 payload bytes")]
    assert files.latest(tmp_path, usable=lambda c: "not this one")[0] is None


def test_objects_are_never_pickled():
    with pytest.raises(TypeError, match="dtype object"):
        files.encode({"a": np.array([object()])})


def _history(acceleration, steps=4, n=6, seed=2):
    """Updates of a linear fixed-point map over two windows; returns the last proposed x."""
    rng = np.random.default_rng(seed)
    a = 0.5 * rng.random((n, n)) / n
    x = rng.random(n)
    for window in range(2):
        acceleration.start_window()
        for _ in range(steps):
            x = acceleration.update(x, a @ x + 1.0)
    return x, a


@pytest.mark.parametrize("kind, params", [("iqn_ils", {"omega": 0.5, "reuse_windows": 2}),
                                          ("aitken", {"omega": 0.5}), ("constant", {"omega": 0.5})])
def test_an_acceleration_put_back_to_its_state_goes_on_bit_for_bit(kind, params):
    original = make_acceleration(kind, **params)
    x, a = _history(original)
    state = files.decode(files.encode({"s": original.get_state()}))["s"]   # as a checkpoint file carries it
    copy = make_acceleration(kind, **params)
    copy.set_state(state)
    for acc in (original, copy):
        acc.start_window()
    for _ in range(3):
        xo, xc = original.update(x, a @ x + 1.0), copy.update(x, a @ x + 1.0)
        assert np.array_equal(xo, xc)
        x = xo


def test_the_explicit_schemes_force_history_is_kept():
    history = ForceAlternation()
    for f in ([1.0, 0.0], [-3.0, 0.1], [9.5, 0.0]):
        history.add(f)
    copy = ForceAlternation()
    copy.set_state(files.decode(files.encode({"s": history.get_state()}))["s"])
    assert copy.add([-30.0, 0.0]) == history.add([-30.0, 0.0]) and copy.describe() == history.describe()


def test_a_state_of_another_form_is_named_where_it_differs():
    reference = {"x": np.zeros((3, 2)), "steps": 4, "t": 0.5, "last": {"dt": 1e-3}, "domain": (np.zeros(2), "stop")}
    same_form(reference, {"x": np.ones((2, 2)), "steps": 5, "t": 0.7, "last": {}, "domain": [np.ones(2), "remove"]},
              "state", resizable=("x",), free=("last",))
    for bad, where in [({**reference, "x": np.zeros((3, 3))}, "state.x: expected shape"),
                       ({**reference, "steps": 4.0}, "state.steps: expected an integer"),
                       ({**reference, "x": np.zeros((3, 2), dtype=np.float32)}, "state.x: expected a float64"),
                       ({k: v for k, v in reference.items() if k != "t"}, "state: expected the keys")]:
        with pytest.raises(ValueError, match=where):
            same_form(reference, bad, "state", free=("last",))


def test_a_fluid_state_carries_its_kept_amg_matrix_and_refuses_one_of_another_size():
    from sphfsi.core.case import load_case
    from sphfsi.fluid_service.participant import FluidParticipant
    from support.paths import DAM
    case, _ = load_case(DAM, ["numerics.dx=0.0146", "case.end_time=0.05"])

    def fluid():
        p = FluidParticipant(case, str(DAM))
        p.initialise()
        return p
    first = fluid()
    first.advance(0.01)
    state = first.get_state()
    rows = len(first.solver.x) + sum(len(b) for b in first.solver.boundaries)
    assert state["ppe"]["shape"] == [rows, rows] and state["ppe"]["uses"] >= 1
    resumed = fluid()
    resumed.set_state(state)
    first.advance(0.03)
    resumed.advance(0.03)
    assert np.array_equal(first.solver.x, resumed.solver.x) and np.array_equal(first.solver.p, resumed.solver.p)
    with pytest.raises(ValueError, match=r"PPE state: a matrix of shape \[5, 5\]"):
        fluid().set_state({**state, "ppe": {**state["ppe"], "shape": [5, 5]}})
