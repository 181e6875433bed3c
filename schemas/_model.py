"""How a message type is declared, encoded and validated.

A message type is a frozen dataclass decorated with :func:`message`; each field is annotated
``Annotated[type, F(unit=..., frame=..., ...)]``. That one declaration is the single source of truth:
the wire encoder, the validating decoder, ``pad schemas`` and the README reference are all derived
from it.

Validation runs in msgspec (C) for the header, the scalars and the arrays' wire maps; the array
dtype/shape/finiteness checks msgspec has no type for are done here, on the wire form.

Wire format (plain msgpack, so a third party needs only the ``msgpack`` package): one map holding
the common header and the body fields side by side::

    {"schema": "pad.ForceFrame", "v": 1, "src": "glove", "seq": 7,
     "t_src": 1700000000000000000, "t_pub": 1700000000000100000,
     "force": {"dtype": "<f4", "shape": [4], "data": b"..."}, "valid": {...}}

numpy arrays travel as ``{"dtype": <numpy dtype str>, "shape": [...], "data": <raw bytes>}``
(little-endian, C order), so dtype and shape survive the bus.
"""
from __future__ import annotations

import functools
import math
import re
import struct
import typing
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Literal

import msgspec
import numpy as np

#: Header keys every message carries; body fields may not reuse them.
HEADER_KEYS = ("schema", "v", "src", "seq", "t_src", "t_pub")

#: Hard limits applied while unpacking untrusted bytes (a hostile payload cannot allocate more).
MAX_PAYLOAD_BYTES = 64 * 1024 * 1024
MAX_STR_LEN = 64 * 1024
MAX_CONTAINER_LEN = 1_000_000
MAX_ARRAY_ELEMENTS = 16 * 1024 * 1024

_ALLOWED_DTYPES = {
    "<f4", "<f8", "<i1", "<i2", "<i4", "<i8", "|i1", "|u1", "<u1", "<u2", "<u4", "<u8", "|b1",
}


_DTYPES = {s: np.dtype(s) for s in _ALLOWED_DTYPES}


class _ArrayWire(msgspec.Struct, frozen=True):
    """Wire form of an array, validated by msgspec in C before numpy sees it."""

    dtype: Literal[tuple(sorted(_ALLOWED_DTYPES))]  # type: ignore[valid-type]
    shape: typing.Annotated[list[typing.Annotated[int, msgspec.Meta(ge=0)]], msgspec.Meta(max_length=8)]
    data: bytes


class SchemaError(ValueError):
    """A message that does not match its schema.

    Attributes name where the problem is: the bus ``key`` it arrived on, the ``schema`` it claimed
    (or ``None`` when not even that could be read), the ``field`` at fault (or ``None``) and the
    ``problem`` in words.
    """

    def __init__(self, problem: str, *, key: str | None = None, schema: str | None = None,
                 field: str | None = None):
        self.problem = problem
        self.key = key
        self.schema = schema
        self.field = field
        super().__init__(self._text())

    def _text(self) -> str:
        where = []
        if self.key:
            where.append(f"key {self.key!r}")
        if self.schema:
            where.append(f"schema {self.schema}")
        if self.field:
            where.append(f"field {self.field!r}")
        return (", ".join(where) + ": " if where else "") + self.problem

    def at(self, key: str) -> "SchemaError":
        """The same error, located on bus key ``key``."""
        return SchemaError(self.problem, key=key, schema=self.schema, field=self.field)


@dataclass(frozen=True)
class F:
    """Field metadata, in the manner of a ROS ``.msg`` comment.

    Parameters
    ----------
    unit : physical unit in brackets in the docs (``"m"``, ``"rad"``, ``"lbf"``, ``"ns"``); ``""`` if none.
    frame : coordinate frame of a spatial quantity (``"camera"``, ``"world"``); ``""`` if none.
    doc : one line saying what the field is, including what sentinels mean.
    dtype : for arrays, the numpy dtype the field must have (``"float32"``).
    shape : for arrays, the shape; ``None`` in a position means any length there.
    finite : for floats and float arrays, NaN and ±inf are rejected when True.
    ge, le : inclusive bounds on numbers (applied element-wise to arrays).
    choices : the allowed values of a string field.
    """

    unit: str = ""
    frame: str = ""
    doc: str = ""
    dtype: str | None = None
    shape: tuple[int | None, ...] | None = None
    finite: bool = True
    ge: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None


@dataclass(frozen=True)
class FieldSpec:
    """One body field of a schema, as derived from its annotation (for docs and checks)."""

    name: str
    type: type
    meta: F
    optional: bool

    def type_text(self) -> str:
        if self.type is np.ndarray:
            shape = "×".join("N" if s is None else str(s) for s in (self.meta.shape or ()))
            text = f"{self.meta.dtype}[{shape}]"
        elif self.type is list:
            text = "list[str]"
        else:
            text = self.type.__name__
        return text + (" | None" if self.optional else "")


class Header(msgspec.Struct, frozen=True):
    """The common header of every message.

    ``t_src`` is the sensor's clock when the data was taken and ``t_pub`` the publisher's wall clock
    when it was sent, both integer nanoseconds since the Unix epoch; ``seq`` counts from 0 per
    publisher and key.
    """

    schema: str
    v: typing.Annotated[int, msgspec.Meta(ge=1)]
    src: typing.Annotated[str, msgspec.Meta(min_length=1, max_length=256)]
    seq: typing.Annotated[int, msgspec.Meta(ge=0)]
    t_src: typing.Annotated[int, msgspec.Meta(ge=0)]
    t_pub: typing.Annotated[int, msgspec.Meta(ge=0)]


class Message(msgspec.Struct, frozen=True, kw_only=True, eq=False):
    """Base of every message type; :func:`message` fills the class attributes."""

    SCHEMA: ClassVar[str]
    VERSION: ClassVar[int]
    FIELDS: ClassVar[tuple[FieldSpec, ...]]
    DOC: ClassVar[str]
    _check: ClassVar[Callable[[Any], None]]
    # each class with array fields gets its generated checks as __post_init__ (see message()),
    # which msgspec runs on construction and on decoding

    def __eq__(self, other: Any) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        for spec in self.FIELDS:
            x, y = getattr(self, spec.name), getattr(other, spec.name)
            if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
                if not (isinstance(x, np.ndarray) and isinstance(y, np.ndarray)
                        and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True)):
                    return False
            elif x != y:
                return False
        return True


_REGISTRY: dict[str, dict[int, type]] = {}
_ENCODERS: dict[type, Callable[[bytes, bytes, Any], bytes]] = {}   # exact class → its encoder
_FLOAT_MAX = 1.7976931348623157e308


def message(name: str, version: int) -> Callable[[type], type]:
    """Declare message type ``name`` version ``version`` from a class of annotated fields.

    Each field is ``Annotated[type, F(...)]`` with type float, int, str, bool, list[str] or
    np.ndarray (optionally ``| None``); a class attribute gives a default. Returns the generated
    frozen msgspec Struct class, registered for decoding.
    """

    def wrap(plain: type) -> type:
        hints = typing.get_type_hints(plain, include_extras=True)
        specs, fields = [], []
        for fname, hint in hints.items():
            spec = _field_spec(name, fname, hint)
            specs.append(spec)
            default = plain.__dict__.get(fname, None if spec.optional else msgspec.NODEFAULT)
            fields.append((fname, _wire_type(spec), default))
        specs = tuple(specs)
        check = _compile_array_checks(specs)
        namespace = {} if check is None else {"__post_init__": check}
        cls = msgspec.defstruct(plain.__name__, fields, bases=(Message,), module=plain.__module__,
                                namespace=namespace, frozen=True, kw_only=True, eq=False)
        cls.__doc__ = plain.__doc__
        cls.SCHEMA, cls.VERSION, cls.FIELDS = name, version, specs
        cls.DOC = " ".join((plain.__doc__ or "").split())
        cls._check = staticmethod(check or _no_check)
        versions = _REGISTRY.setdefault(name, {})
        if version in versions:
            raise TypeError(f"schema {name} v{version} is declared twice")
        versions[version] = cls
        cls._decoder = msgspec.msgpack.Decoder(cls)
        _ENCODERS[cls] = _compile_encoder(specs)
        return cls

    return wrap


def _no_check(msg: Any) -> None:
    """The array checks of a schema without array fields."""


def _field_spec(schema: str, name: str, hint: Any) -> FieldSpec:
    if name in HEADER_KEYS:
        raise TypeError(f"{schema}: field {name!r} clashes with a header key")
    if typing.get_origin(hint) is not typing.Annotated:
        raise TypeError(f"{schema}.{name}: annotate as Annotated[type, F(...)]")
    base, *extras = typing.get_args(hint)
    meta = next((e for e in extras if isinstance(e, F)), None)
    if meta is None:
        raise TypeError(f"{schema}.{name}: missing F(...) metadata")
    optional = False
    args = typing.get_args(base)
    if type(None) in args:
        optional = True
        base = next(a for a in args if a is not type(None))
    if typing.get_origin(base) is list:
        base = list
    if base not in (float, int, str, bool, list, np.ndarray):
        raise TypeError(f"{schema}.{name}: unsupported field type {base!r}")
    if base is np.ndarray and (meta.dtype is None or meta.shape is None):
        raise TypeError(f"{schema}.{name}: arrays need dtype and shape in F(...)")
    return FieldSpec(name, base, meta, optional)


def _wire_type(spec: FieldSpec) -> Any:
    """The msgspec type that checks a scalar field's type, bounds and choices in C."""
    m = spec.meta
    if spec.type is float:
        lo = m.ge if m.ge is not None else (-_FLOAT_MAX if m.finite else None)
        hi = m.le if m.le is not None else (_FLOAT_MAX if m.finite else None)
        t = typing.Annotated[float, msgspec.Meta(ge=lo, le=hi)] if (lo, hi) != (None, None) else float
    elif spec.type is int:
        t = typing.Annotated[int, msgspec.Meta(ge=m.ge, le=m.le)] if (m.ge, m.le) != (None, None) else int
    elif spec.type is str:
        t = Literal[m.choices] if m.choices else typing.Annotated[str, msgspec.Meta(max_length=MAX_STR_LEN)]
    elif spec.type is list:
        t = list[str]
    elif spec.type is np.ndarray:
        t = _ArrayWire  # turned into an ndarray by the message's __post_init__
    else:
        t = spec.type
    return (t | None) if spec.optional else t


def _compile_array_checks(specs: tuple[FieldSpec, ...]) -> Callable[[Any], None] | None:
    """dtype, shape, finiteness and bounds of each array field (msgspec has no type for these).

    This runs for every message built or received, so it is generated per schema as straight-line
    Python (no loop over fields, no tuple unpacking, constants bound as globals): an array built in
    this process is checked where it is; a just-decoded wire form has its dtype string and shape
    list compared with the expected ones and the array is built once from its bytes. ``None`` when
    the schema has no array field (nothing to check).
    """
    ns: dict[str, Any] = {"_type": type, "_nd": np.ndarray, "_AW": _ArrayWire, "_sum": sum,
                          "_min": min, "_max": max, "_isfinite": np.isfinite,
                          "_frombuffer": np.frombuffer, "_force_setattr": msgspec.structs.force_setattr,
                          "_check_shape": _check_shape, "_wire_to_array": _wire_to_array,
                          "_npdtype": np.dtype}
    lines = ["def check(msg):"]
    for i, spec in enumerate(specs):
        if spec.type is not np.ndarray:
            continue
        m = spec.meta
        dtype = _DTYPES.get(np.dtype(m.dtype).str, np.dtype(m.dtype))
        shape = tuple(m.shape)
        fixed = list(shape) if None not in shape else None
        size = math.prod(shape) if fixed is not None else None
        finite = m.finite and dtype.kind == "f"
        name, q = spec.name, repr(spec.name)
        DT, DS, SH, FX = f"_DT{i}", f"_DS{i}", f"_SH{i}", f"_FX{i}"
        GE, LE = f"_GE{i}", f"_LE{i}"
        ns.update({DT: dtype, DS: dtype.str, SH: shape, FX: fixed, GE: m.ge, LE: m.le})
        # finiteness and bounds of `arr` (a valid array of this field), as before: Python on the
        # values of a short array (numpy's per-call overhead dominates there), numpy otherwise;
        # `raw` is an expression for the array's little-endian bytes

        def tail(raw: str) -> list[str]:
            args = (q, finite, m.ge, m.le, GE, LE, raw, dtype.itemsize)
            if not (finite or m.ge is not None or m.le is not None):
                return []
            if size is not None:        # size known here: the branch is taken now, not per message
                return _value_checks(*args, small=size <= 64, one_d=len(shape) == 1) if size else []
            return (["size = arr.size", "if size:", "    if size <= 64:"]
                    + ["        " + s for s in _value_checks(*args, small=True, one_d=False)]
                    + ["    else:"]
                    + ["        " + s for s in _value_checks(*args, small=False, one_d=False)])

        lines.append(f"    v = msg.{name}")
        lines.append("    if _type(v) is _nd:  # constructed in this process")
        lines.append("        arr = v")
        lines.append(f"        if arr.dtype is not {DT} and arr.dtype != {DT}:")
        lines.append(f"            raise ValueError(f\"field {q}: dtype {{arr.dtype}} where {{{DT}}} is required\")")
        lines.append(f"        if arr.shape != {SH}:")
        lines.append(f"            _check_shape({q}, arr.shape, {SH})")
        lines += ["        " + s for s in tail("arr.tobytes()")]
        lines.append("    elif _type(v) is _AW:  # just decoded: check the wire form, build the array once")
        lines.append(f"        if v.dtype != {DS}:")
        lines.append(f"            raise ValueError(f\"field {q}: dtype {{_npdtype(v.dtype)}} where {{{DT}}} is required\")")
        if fixed is not None:
            build = (f"_frombuffer(v.data, {DT})" if len(shape) == 1 else f"_nd({FX}, {DT}, v.data)")
            lines.append(f"        if v.shape == {FX} and len(v.data) == {size * dtype.itemsize}:")
            lines.append(f"            arr = {build}")
            lines.append("        else:")
            lines.append(f"            _check_shape({q}, tuple(v.shape), {SH})")
            lines.append(f"            arr = _wire_to_array({q}, v)")
        else:
            lines.append(f"        _check_shape({q}, tuple(v.shape), {SH})")
            lines.append(f"        arr = _wire_to_array({q}, v)")
        lines.append(f"        _force_setattr(msg, {q}, arr)")
        lines += ["        " + s for s in tail("v.data")]
        lines.append("    elif v is not None:")
        lines.append(f"        raise ValueError(f\"field {q}: expected a numpy array, got {{_type(v).__name__}}\")")
    if len(lines) == 1:
        return None
    exec(compile("\n".join(lines), f"<array checks>", "exec"), ns)
    return ns["check"]


def _value_checks(q: str, finite: bool, ge, le, GE: str, LE: str, raw: str, itemsize: int, *,
                  small: bool, one_d: bool) -> list[str]:
    """Lines checking finiteness and bounds of ``arr``, a valid array of its field."""
    out = []
    if small and (ge is not None or le is not None or finite):
        if ge is None and le is None and itemsize in (4, 8):   # float32, float64 only
            # finiteness alone, of a short float array, from its bytes: NaN and ±inf have every
            # exponent bit set, so the byte holding the sign and the exponent's top 7 bits (the
            # last of each little-endian element) is 0x7f or 0xff; where no such byte occurs every
            # value is finite, and where one does (also |x| ≥ 2^1023, 2^127 for float32) numpy
            # decides. Exact, and ~3× faster than summing the values as Python floats.
            out.append(f"hb = {raw}[{itemsize - 1}::{itemsize}]")
            out.append("if (0x7F in hb or 0xFF in hb) and not _isfinite(arr).all():")
            out.append(f"    raise ValueError(\"field {q}: contains NaN or inf\")")
            return out
        out.append("vals = arr.tolist()" if one_d else "vals = arr.ravel().tolist()")
    if finite:
        if small:   # a sum that is finite proves every term finite; if not, numpy decides (overflow)
            out.append("total = _sum(vals)")
            out.append("if total - total != 0.0 and not _isfinite(arr).all():")
        else:
            out.append("if not _isfinite(arr).all():")
        out.append(f"    raise ValueError(\"field {q}: contains NaN or inf\")")
    if ge is not None:
        out.append(f"lo = _min(vals)" if small else "lo = arr.min()")
        out.append(f"if lo < {GE}:")
        out.append(f"    raise ValueError(f\"field {q}: value {{lo!r}} is below the minimum {{{GE}}}\")")
    if le is not None:
        out.append(f"hi = _max(vals)" if small else "hi = arr.max()")
        out.append(f"if hi > {LE}:")
        out.append(f"    raise ValueError(f\"field {q}: value {{hi!r}} is above the maximum {{{LE}}}\")")
    return out


def _check_shape(name: str, got: tuple, shape: tuple) -> None:
    if len(got) != len(shape) or any(w is not None and w != s for w, s in zip(shape, got)):
        want = str(tuple("N" if w is None else w for w in shape)).replace("'", "")
        raise ValueError(f"field {name!r}: shape {got} where {want} is required")


# --- arrays ---------------------------------------------------------------------------------------

def _wire_to_array(name: str, w: _ArrayWire) -> np.ndarray:
    dt = _DTYPES[w.dtype]
    count = math.prod(w.shape)
    if count > MAX_ARRAY_ELEMENTS:
        raise ValueError(f"field {name!r}: array of {count} elements exceeds the limit of "
                         f"{MAX_ARRAY_ELEMENTS}")
    if len(w.data) != count * dt.itemsize:
        raise ValueError(f"field {name!r}: array data has {len(w.data)} bytes; shape "
                         f"{tuple(w.shape)} of {dt} needs {count * dt.itemsize}")
    return np.ndarray(w.shape, dt, w.data)


def encode_array(a: np.ndarray) -> dict:
    """Wire form of a numpy array: little-endian, C order (``tobytes`` gives C order always)."""
    a = np.asarray(a)
    dstr = a.dtype.str
    if dstr[0] == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
        dstr = a.dtype.str
    return {"dtype": dstr, "shape": list(a.shape), "data": a.tobytes()}


def _enc_hook(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return encode_array(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    raise NotImplementedError(f"cannot encode {type(obj).__name__}")


_header_decoder = msgspec.msgpack.Decoder(Header)
_decode_header = _header_decoder.decode
_encoder = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
_AT = re.compile(r" - at `\$\.([A-Za-z_][A-Za-z_0-9]*)[^`]*`")
_MISSING = re.compile(r"^Object missing required field `([A-Za-z_][A-Za-z_0-9]*)`")
_FIELD = re.compile(r"^field '([A-Za-z_][A-Za-z_0-9]*)': ")


def _translate(e: msgspec.MsgspecError, schema: str | None) -> SchemaError:
    """msgspec's message (``Expected `int`, got `str` - at `$.seq```) → a SchemaError with field."""
    text = str(e)
    field = None
    m = _AT.search(text)
    if m:
        field, text = m.group(1), text[:m.start()] + text[m.end():]
    else:
        m = _FIELD.match(text)
        if m:
            field, text = m.group(1), text[m.end():]
        elif _MISSING.match(text):
            field, text = _MISSING.match(text).group(1), "missing"
    if isinstance(e, msgspec.DecodeError) and not isinstance(e, msgspec.ValidationError):
        text = f"not a msgpack message ({text})"
    return SchemaError(text.rstrip(" -")[:300], schema=schema, field=field)


def read_header(payload: bytes) -> Header:
    """Validate and return the common header of a message."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise SchemaError(f"payload of {len(payload)} bytes exceeds the limit {MAX_PAYLOAD_BYTES}")
    try:
        return _header_decoder.decode(payload)
    except msgspec.MsgspecError as e:
        raise _translate(e, None) from None
    except RecursionError:
        raise SchemaError("nesting too deep") from None
    except UnicodeDecodeError as e:  # msgspec lets invalid UTF-8 in a string through as this
        raise SchemaError(f"a string is not valid UTF-8 ({e.reason} at byte {e.start})") from None


def lookup(name: str, version: int) -> type:
    """The message class for ``name`` at ``version``; :class:`SchemaError` if unknown."""
    versions = _REGISTRY.get(name)
    if versions is None:
        raise SchemaError(f"unknown schema {name!r}"[:200])
    cls = versions.get(version)
    if cls is None:
        known = ", ".join(str(k) for k in sorted(versions))
        raise SchemaError(f"unknown version {version} (known: {known})", schema=name, field="v")
    return cls


def latest(name: str) -> type:
    """The newest version of schema ``name``; ValueError naming the known ones if unknown."""
    versions = _REGISTRY.get(name)
    if not versions:
        raise ValueError(f"unknown schema {name!r} (known: {', '.join(sorted(_REGISTRY))})")
    return versions[max(versions)]


def decode(payload: bytes, key: str | None = None,
           expect: tuple[type, ...] | None = None) -> tuple[Header, Any]:
    """Decode and validate one message.

    Parameters
    ----------
    payload : the msgpack bytes as received.
    key : the bus key it arrived on, for the error text.
    expect : the message classes allowed on this key; ``None`` allows any registered schema.

    Returns
    -------
    (Header, message) — the message is an instance of its schema's class.

    Raises
    ------
    SchemaError naming key, schema, field and problem.
    """
    try:
        # the common case inline (read_header and lookup are the same steps with their errors)
        try:
            hdr = _decode_header(payload) if len(payload) <= MAX_PAYLOAD_BYTES else None
        except (msgspec.MsgspecError, RecursionError, UnicodeDecodeError):
            hdr = None
        if hdr is None:
            read_header(payload)   # raises the SchemaError that says what is wrong
        versions = _REGISTRY.get(hdr.schema)
        cls = versions.get(hdr.v) if versions is not None else None
        if cls is None:
            cls = lookup(hdr.schema, hdr.v)   # raises: unknown schema or version
        if expect is not None and cls not in expect:
            allowed = ", ".join(f"{c.SCHEMA} v{c.VERSION}" for c in expect)
            raise SchemaError(f"this key carries {allowed}", schema=hdr.schema)
        try:
            return hdr, cls._decoder.decode(payload)
        except msgspec.MsgspecError as e:
            raise _translate(e, hdr.schema) from None
        except RecursionError:
            raise SchemaError("nesting too deep", schema=hdr.schema) from None
        except UnicodeDecodeError as e:
            raise SchemaError(f"a string is not valid UTF-8 ({e.reason} at byte {e.start})",
                              schema=hdr.schema) from None
    except SchemaError as e:
        raise (e.at(key) if key else e) from None


def _map_body(b: bytes) -> tuple[int, bytes]:
    """(entry count, entry bytes) of a msgpack map, without its map header."""
    first = b[0]
    if first & 0xF0 == 0x80:
        return first & 0x0F, b[1:]
    if first == 0xDE:
        return int.from_bytes(b[1:3], "big"), b[3:]
    return int.from_bytes(b[1:5], "big"), b[5:]


@functools.lru_cache(maxsize=1024)
def _header_prefix(schema: str, version: int, src: str) -> bytes:
    """The constant part of a publisher's header, packed once."""
    _, b = _map_body(_encoder.encode({"schema": schema, "v": version, "src": src}))
    return b


# seq, t_src, t_pub as fixed-width uint64 (0xcf): valid msgpack, packed in one struct call
_HEADER_INTS = struct.Struct(">4sBQ6sBQ6sBQ")


def header_prefix(cls: type, src: str) -> bytes:
    """The constant part of the header of ``cls`` messages from ``src`` (a publisher packs it once)."""
    return _header_prefix(cls.SCHEMA, cls.VERSION, src)


def encode_with(prefix: bytes, msg: Any, seq: int, t_src: int, t_pub: int) -> bytes:
    """:func:`encode` with the header's constant part already packed (the publisher's hot path)."""
    return _ENCODERS.get(type(msg), _encode_general)(prefix, msg, seq, t_src, t_pub)


def encoder(cls: type) -> Callable[[bytes, Any, int, int, int], bytes]:
    """``enc(prefix, msg, seq, t_src, t_pub)``, :func:`encode_with` for messages of exactly ``cls``.

    A publisher looks it up once; the message must be an instance of ``cls`` itself (the publisher
    checks that before calling).
    """
    return _ENCODERS.get(cls, _encode_general)


def _header_ints(seq: int, t_src: int, t_pub: int) -> bytes:
    """The header's seq, t_src, t_pub entries; ValueError when one is negative."""
    try:
        return _HEADER_INTS.pack(b"\xa3seq", 0xCF, seq, b"\xa5t_src", 0xCF, t_src, b"\xa5t_pub", 0xCF, t_pub)
    except struct.error:   # also what a negative number gives: say which rule it breaks
        if seq < 0 or t_src < 0 or t_pub < 0:
            raise ValueError(f"header seq/t_src/t_pub must be ≥ 0, got {seq}/{t_src}/{t_pub}") from None
        raise


def _compile_encoder(specs: tuple[FieldSpec, ...]) -> Callable[[bytes, Any, int, int, int], bytes]:
    """``enc(prefix, msg, seq, t_src, t_pub)``: the whole message, header and body, as msgpack bytes.

    Generated per schema, byte for byte what msgspec writes for the Struct (one map, fields in
    declaration order) after the header: each field's key is packed once here, a scalar value by
    the same encoder (a run of three or more as one tuple, whose array body is the map's body),
    and an array of fixed dtype and shape as its wire map's constant start (``dtype``, ``shape``,
    the ``data`` key and bin length) followed by ``tobytes()``, with no dict built and no hook
    called. Anything else (an array of another dtype or shape, ``None``, a wrong type) takes the
    general path, which encodes the Struct through msgspec and the hook.
    """
    n = 6 + len(specs)
    head = bytes((0x80 | n,)) if n < 16 else b"\xde" + n.to_bytes(2, "big")
    ns: dict[str, Any] = {"_join": b"".join, "_enc": _encoder.encode, "_type": type,
                          "_nd": np.ndarray, "_general": _encode_general, "_HEAD": head,
                          "_pack": _HEADER_INTS.pack, "_StructError": struct.error,
                          "_header_ints": _header_ints}
    loads: list[str] = []
    conds: list[str] = []
    parts = ["_HEAD", "prefix", "ints"]
    run: list[FieldSpec] = []

    def flush() -> None:
        if len(run) >= 3:
            items = ", ".join(f"{s.name!r}, msg.{s.name}" for s in run)
            parts.append(f"_enc(({items},))[{1 if 2 * len(run) < 16 else 3}:]")
        else:
            for s in run:
                ns[f"_K_{s.name}"] = _encoder.encode(s.name)
                parts.extend((f"_K_{s.name}", f"_enc(msg.{s.name})"))
        run.clear()

    for i, spec in enumerate(specs):
        m = spec.meta
        if spec.type is np.ndarray and None not in m.shape:
            flush()
            dtype = _DTYPES.get(np.dtype(m.dtype).str, np.dtype(m.dtype))
            shape = tuple(m.shape)
            whole = _encoder.encode(encode_array(np.zeros(shape, dtype)))
            K, P, DT, SH = f"_K_{spec.name}", f"_P{i}", f"_DT{i}", f"_SH{i}"
            ns.update({K: _encoder.encode(spec.name), DT: dtype, SH: shape,
                       P: whole[:len(whole) - math.prod(shape) * dtype.itemsize]})
            loads.append(f"    a{i} = msg.{spec.name}\n")
            conds.append(f"_type(a{i}) is _nd and a{i}.dtype is {DT} and a{i}.shape == {SH}")
            parts.extend((K, P, f"a{i}.tobytes()"))
        else:
            run.append(spec)
    flush()
    body = f"    return _join(({', '.join(parts)},))"
    if conds:
        body = ("".join(loads) + f"    if {' and '.join(conds)}:\n    " + body
                + "\n    return _general(prefix, msg, seq, t_src, t_pub)")
    # the header's ints in one struct call; struct's range error becomes _header_ints' ValueError
    ints = ("    try:\n"
            "        ints = _pack(b'\\xa3seq', 0xCF, seq, b'\\xa5t_src', 0xCF, t_src, b'\\xa5t_pub', 0xCF, t_pub)\n"
            "    except _StructError:\n"
            "        ints = _header_ints(seq, t_src, t_pub)\n")
    exec(compile(f"def enc(prefix, msg, seq, t_src, t_pub):\n{ints}{body}\n", "<encoder>", "exec"), ns)
    return ns["enc"]


def _encode_general(prefix: bytes, msg: Any, seq: int, t_src: int, t_pub: int) -> bytes:
    """Header and body of any message, the body encoded as a Struct by msgspec (arrays by the hook)."""
    ints = _header_ints(seq, t_src, t_pub)
    n_b, body = _map_body(_encoder.encode(msg))
    n = 6 + n_b
    head = bytes((0x80 | n,)) if n < 16 else b"\xde" + n.to_bytes(2, "big")
    return b"".join((head, prefix, ints, body))


def encode(msg: Any, *, src: str, seq: int, t_src: int, t_pub: int) -> bytes:
    """Pack ``msg`` with its header into one msgpack map (header and body entries side by side)."""
    return encode_with(header_prefix(type(msg), src), msg, seq, t_src, t_pub)


def registered() -> list[type]:
    """Every declared message class, all versions."""
    return [cls for versions in _REGISTRY.values() for _, cls in sorted(versions.items())]
