"""Schemas: round trips, typed errors, and property-based decoding of hostile input."""
import math

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pad import schemas as S


def sample_messages():
    rng = np.random.default_rng(0)
    return [
        S.Tick(n=3, values=rng.standard_normal(16)),
        S.SkeletonFrame(joints=rng.standard_normal((20, 3)).astype(np.float32),
                        tracked=np.ones(20, bool), arm_angles=np.zeros(8, np.float32)),
        S.SkeletonFrame(joints=np.zeros((20, 3), np.float32), tracked=np.zeros(20, bool),
                        arm_angles=None),
        S.GloveFrame(angles=np.zeros((3, 3), np.float32)),
        S.ForceFrame(force=np.array([0, 0.5, 1, 0.2], np.float32), valid=np.ones(4, bool)),
        S.PointCloud(xyz=rng.random((100, 3)).astype(np.float32),
                     rgb=rng.integers(0, 255, (100, 3)).astype(np.uint8),
                     T_world_camera=np.eye(4), mode="scene", view=0),
        S.MarkerPoses(ids=np.array([1, 7], np.int32), pos=np.zeros((2, 3)),
                      quat=np.tile([0, 0, 0, 1.0], (2, 1))),
        S.MocapFrame(names=["wrist", "torso"], pos=np.zeros((2, 3), np.float32),
                     visible=np.array([True, False])),
        S.Status(state="running", actor="x", pid=1, uptime_s=1.5, msgs_in=1, msgs_out=2,
                 rejected=0, dropped=0, replaced=0, queue_depth=0, queue_capacity=10),
        S.Rejection(key="pad/a", claimed_schema="pad.Tick", field="n", problem="bad", count=1),
    ]


@pytest.mark.parametrize("msg", sample_messages(), ids=lambda m: m.SCHEMA)
def test_round_trip_keeps_values_dtype_and_shape(msg):
    payload = S.encode(msg, src="t", seq=5, t_src=10, t_pub=11)
    hdr, back = S.decode(payload, "pad/x")
    assert hdr == S.Header(msg.SCHEMA, msg.VERSION, "t", 5, 10, 11)
    assert back == msg
    for f in msg.FIELDS:
        a = getattr(msg, f.name)
        if isinstance(a, np.ndarray):
            assert getattr(back, f.name).dtype == a.dtype
            assert getattr(back, f.name).shape == a.shape


def test_plain_msgpack_reads_the_wire_format():
    """A third party needs only msgpack: the header and fields are a flat map."""
    payload = S.encode(S.ForceFrame(force=np.zeros(4, np.float32), valid=np.ones(4, bool)),
                       src="glove", seq=0, t_src=1, t_pub=2)
    d = msgpack.unpackb(payload)
    assert d["schema"] == "pad.ForceFrame" and d["v"] == 1 and d["src"] == "glove"
    assert d["force"]["dtype"] == "<f4" and d["force"]["shape"] == [4]
    assert np.frombuffer(d["force"]["data"], "<f4").shape == (4,)


def test_plain_msgpack_writer_is_accepted():
    data = {"schema": "pad.ForceFrame", "v": 1, "src": "mine", "seq": 0, "t_src": 1, "t_pub": 1,
            "force": {"dtype": "<f4", "shape": [4], "data": np.full(4, 0.25, "<f4").tobytes()},
            "valid": {"dtype": "|b1", "shape": [4], "data": bytes([1, 1, 0, 1])}}
    _, msg = S.decode(msgpack.packb(data), "pad/sensor/force")
    assert msg.valid.tolist() == [True, True, False, True]


def _mutated(mutate):
    payload = S.encode(S.ForceFrame(force=np.zeros(4, np.float32), valid=np.ones(4, bool)),
                       src="g", seq=0, t_src=1, t_pub=1)
    d = msgpack.unpackb(payload)
    mutate(d)
    return msgpack.packb(d)


@pytest.mark.parametrize("mutate, field, words", [
    (lambda d: d.update(v=2), "v", "unknown version 2"),
    (lambda d: d.update(schema="pad.Nope"), None, "unknown schema"),
    (lambda d: d.update(seq=-1), "seq", ">= 0"),
    (lambda d: d.update(src=""), "src", "length"),
    (lambda d: d.pop("force"), "force", "missing"),
    (lambda d: d["force"].update(dtype="<f8"), "force", "dtype float64 where float32"),
    (lambda d: d["force"].update(data=np.array([0, 0, 2, 0], "<f4").tobytes()), "force", "maximum"),
    (lambda d: d["force"].update(data=np.array([0, np.nan, 0, 0], "<f4").tobytes()), "force", "NaN"),
    (lambda d: d["force"].update(shape=[2, 2]), "force", "shape"),
    (lambda d: d.update(force="heavy"), "force", "object"),
])
def test_typed_error_names_key_schema_field_and_problem(mutate, field, words):
    with pytest.raises(S.SchemaError) as e:
        S.decode(_mutated(mutate), "pad/sensor/force")
    assert e.value.key == "pad/sensor/force"
    assert e.value.field == field
    assert words in str(e.value)


def test_wrong_schema_for_key_is_rejected():
    payload = S.encode(S.Tick(n=0, values=np.zeros(16)), src="t", seq=0, t_src=0, t_pub=0)
    with pytest.raises(S.SchemaError, match="this key carries pad.ForceFrame"):
        S.decode(payload, "pad/sensor/force", (S.ForceFrame,))


def test_constructing_a_bad_message_fails_at_the_source():
    with pytest.raises(ValueError, match="field 'values': shape"):
        S.Tick(n=0, values=np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        S.Tick(n=0, values=np.full(16, np.nan))


def test_nan_where_allowed_and_forbidden():
    with pytest.raises(S.SchemaError, match="uptime_s"):
        S.decode(msgpack.packb({**msgpack.unpackb(S.encode(sample_messages()[8], src="a", seq=0,
                                                           t_src=0, t_pub=0)),
                                "uptime_s": math.nan}))


# --- property-based: hostile bytes never crash the decoder ---------------------------------------

VALID = [S.encode(m, src="p", seq=1, t_src=2, t_pub=3) for m in sample_messages()]


def _decode_or_typed_error(payload: bytes, expect=None) -> None:
    try:
        hdr, msg = S.decode(payload, "pad/fuzz", expect)
    except S.SchemaError as e:
        assert e.key == "pad/fuzz"
        assert e.problem
    else:
        assert isinstance(hdr, S.Header)
        type(msg)._check(msg)  # anything accepted really is valid


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_give_the_typed_error(payload):
    _decode_or_typed_error(payload)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(VALID), st.data())
def test_truncated_payloads_give_the_typed_error(payload, data):
    cut = data.draw(st.integers(0, len(payload) - 1))
    with pytest.raises(S.SchemaError):
        S.decode(payload[:cut], "pad/fuzz")


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(VALID), st.data())
def test_flipped_bytes_never_crash(payload, data):
    b = bytearray(payload)
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(b) - 1))
        b[i] = data.draw(st.integers(0, 255))
    _decode_or_typed_error(bytes(b))


msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=20)
    | st.binary(max_size=40),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=8), children,
                                                                      max_size=5),
    max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(VALID), st.text(max_size=12), msgpack_values)
def test_wrong_types_in_any_field_give_the_typed_error(payload, _key, value):
    d = msgpack.unpackb(payload)
    for k in list(d):
        _decode_or_typed_error(msgpack.packb({**d, k: value}))


@settings(max_examples=50, deadline=None)
@given(st.integers(2, 200_000))
def test_deep_nesting_is_rejected(depth):
    _decode_or_typed_error(b"\x91" * depth + b"\xc0")
    _decode_or_typed_error(b"\x81\xa1a" * depth + b"\xc0")


def test_huge_declared_array_is_rejected_without_allocating():
    d = msgpack.unpackb(VALID[0])
    d["values"] = {"dtype": "<f8", "shape": [10**9, 10**9], "data": b""}
    with pytest.raises(S.SchemaError, match="shape"):
        S.decode(msgpack.packb(d), "pad/x")
    cloud = msgpack.unpackb(VALID[5])     # xyz is (N, 3): only the element limit stops it
    cloud["xyz"] = {"dtype": "<f4", "shape": [10**9, 3], "data": b""}
    with pytest.raises(S.SchemaError, match="exceeds the limit"):
        S.decode(msgpack.packb(cloud), "pad/x")


def test_every_schema_documents_units_and_meaning():
    for cls in S.registered():
        assert cls.DOC, cls
        for f in cls.FIELDS:
            assert f.meta.doc, f"{cls.SCHEMA}.{f.name} has no doc"
            if f.type is np.ndarray and f.meta.dtype.startswith("float") and "quaternion" not in f.meta.doc:
                assert f.meta.unit or f.name in ("values",), f"{cls.SCHEMA}.{f.name} has no unit"


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_the_byte_level_finiteness_check_misses_no_nan_or_inf(bad):
    """Short float arrays are checked from their bytes (NaN and ±inf have every exponent bit
    set): every position, float64 and float32 (the force frame), built here and decoded; the
    largest finite values pass."""
    for i in range(16):
        v = np.linspace(-1, 1, 16)
        v[i] = bad
        with pytest.raises(ValueError, match="NaN or inf"):
            S.Tick(n=0, values=v)
    big = np.full(16, np.finfo(np.float64).max)
    big[::2] *= -1
    assert np.array_equal(S.Tick(n=0, values=big).values, big)
    vals32 = np.array([[0.5, 3e38, -3e38], [0, 1, 2], [3, 4, 5]], "<f4")
    good = S.encode(S.GloveFrame(angles=vals32), src="t", seq=0, t_src=1, t_pub=1)
    d = msgpack.unpackb(good, raw=False)
    for i in range(9):
        arr = vals32.copy()
        arr.flat[i] = bad
        d["angles"]["data"] = arr.tobytes()
        with pytest.raises(S.SchemaError, match="NaN"):
            S.decode(msgpack.packb(d), "pad/sensor/glove", (S.GloveFrame,))
    assert S.decode(good, "pad/sensor/glove", (S.GloveFrame,))[1].angles[0, 2] == np.float32(-3e38)


def test_every_key_names_the_schema_it_carries():
    """bus.keys.schema_of: fixed keys, per-actor keys (pad/status/{actor}), and None for keys
    PAD does not define (`pad topic echo` then takes any registered schema)."""
    from pad.bus import keys

    assert keys.schema_of("pad/sensor/force") is S.ForceFrame
    assert keys.schema_of("pad/status/objects") is S.Status
    assert keys.schema_of("pad/error/actions") is S.Rejection
    assert keys.schema_of("pad/status/a/b") is None and keys.schema_of("pad/mine") is None
