"""Results as JSON that cannot execute code: numpy arrays, tables and the pipeline's dataclasses.

``dumps(value)`` and ``loads(text)`` round-trip every value the per-trial stages return:
``None``, ``bool``, ``int``, ``float`` (NaN and inf included), ``str``, lists, tuples, dicts
(any hashable keys), numpy arrays and scalars (raw bytes, base64, so bit-exact),
``pandas.DataFrame`` and frozen or plain dataclasses defined inside ``pipeline``. A list of
table rows (dicts with the same ``str`` keys, in the same order) is written as its keys once and
a list of values per row, most of them plain JSON: the rows of a subject's tables are most of
what a run stores, and encoding them value by value cost the main process 0.4 s per subject
(docs/scale.md). Decoding only
ever builds those types: a dataclass name outside ``pipeline`` or one that is not a dataclass is
refused, so a crafted entry can at worst be rejected, never run.
"""

from __future__ import annotations

import base64
import dataclasses
import importlib
import json
from typing import Any

import numpy as np
import pandas as pd


class DecodeError(ValueError):
    """Text that is not an encoding this module wrote."""


def dumps(value: Any) -> str:
    """JSON text of ``value`` (deterministic: same value, same text)."""
    return json.dumps(_encode(value), separators=(",", ":"), sort_keys=True)


def loads(text: str | bytes) -> Any:
    """The value ``dumps`` encoded; raises ``DecodeError`` for anything else."""
    try:
        return _decode(json.loads(text))
    except DecodeError:
        raise
    except (ValueError, TypeError, KeyError, AttributeError, ImportError) as exc:
        raise DecodeError(f"not a cache encoding: {exc}") from None


def _array(a: np.ndarray) -> dict:
    if a.dtype.hasobject:
        return {"$obj": [_encode(x) for x in a.ravel().tolist()], "shape": list(a.shape)}
    data = np.ascontiguousarray(a)
    return {
        "$nd": data.dtype.str,
        "shape": list(a.shape),
        "b64": base64.b64encode(data.tobytes()).decode("ascii"),
    }


#: Values json writes exactly as they are (``float`` by repr, NaN and inf included).
_PLAIN = frozenset((str, int, float, bool, type(None)))


def _rows(v: list) -> dict | None:
    """``{"$rows": keys, "values": [[value, ...] per row]}`` when every item of ``v`` is a dict
    with the keys of the first, in its order, all ``str``; else None. A value that is not
    plain JSON is encoded (a JSON object or list, which a plain value never is)."""
    keys = list(v[0]) if type(v[0]) is dict else None
    if not keys or any(type(k) is not str for k in keys):
        return None
    values = []
    for row in v:
        if type(row) is not dict or list(row) != keys:
            return None
        values.append([x if type(x) in _PLAIN else _encode(x) for x in row.values()])
    return {"$rows": keys, "values": values}


def _encode(v: Any) -> Any:
    if v is None or isinstance(v, (bool, str)):
        return v
    if type(v) in (int, float):
        return v  # json writes floats by repr: exact, NaN and inf included
    if isinstance(v, np.ndarray):
        return _array(v)
    if isinstance(v, np.generic):
        return {"$np": _array(np.asarray(v))}
    if isinstance(v, pd.DataFrame):
        return {
            "$df": [str(c) for c in v.columns],
            "dtypes": [str(t) for t in v.dtypes],
            "columns": [_array(v[c].to_numpy()) for c in v.columns],
            "index": _array(v.index.to_numpy()),
        }
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        cls = type(v)
        fields = {f.name: _encode(getattr(v, f.name)) for f in dataclasses.fields(v)}
        return {"$dc": f"{cls.__module__}:{cls.__qualname__}", "fields": fields}
    if isinstance(v, tuple):
        return {"$tuple": [_encode(x) for x in v]}
    if isinstance(v, list):
        return (v and _rows(v)) or [_encode(x) for x in v]
    if isinstance(v, dict):
        return {"$dict": [[_encode(k), _encode(x)] for k, x in v.items()]}
    raise TypeError(f"cannot encode a {type(v).__name__} for the cache")


def _decode_array(d: dict) -> np.ndarray:
    shape = tuple(int(n) for n in d["shape"])
    if "$obj" in d:
        out = np.empty(len(d["$obj"]), dtype=object)
        out[:] = [_decode(x) for x in d["$obj"]]
        return out.reshape(shape)
    dtype = np.dtype(d["$nd"])
    if dtype.hasobject:
        raise DecodeError("object dtype in a raw array")
    return np.frombuffer(base64.b64decode(d["b64"]), dtype=dtype).reshape(shape).copy()


def _dataclass(name: str) -> type:
    module, _, qualname = name.partition(":")
    if module != "pipeline" and not module.startswith("pipeline."):
        raise DecodeError(f"refusing to build {name!r}: not a pipeline type")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
        raise DecodeError(f"refusing to build {name!r}: not a dataclass")
    return obj


def _decode(v: Any) -> Any:
    if isinstance(v, list):
        return [_decode(x) for x in v]
    if not isinstance(v, dict):
        return v
    if "$nd" in v or "$obj" in v:
        return _decode_array(v)
    if "$np" in v:
        return _decode_array(v["$np"])[()]
    if "$tuple" in v:
        return tuple(_decode(x) for x in v["$tuple"])
    if "$dict" in v:
        return {_decode(k): _decode(x) for k, x in v["$dict"]}
    if "$rows" in v:
        keys = v["$rows"]
        return [
            dict(zip(keys, [x if type(x) in _PLAIN else _decode(x) for x in row], strict=True))
            for row in v["values"]
        ]
    if "$df" in v:
        columns = {c: _decode_array(a) for c, a in zip(v["$df"], v["columns"], strict=True)}
        df = pd.DataFrame(columns, index=_decode_array(v["index"]))
        return df.astype(dict(zip(v["$df"], v["dtypes"], strict=True)))
    if "$dc" in v:
        cls = _dataclass(v["$dc"])
        values = {k: _decode(x) for k, x in v["fields"].items()}
        names = {f.name for f in dataclasses.fields(cls)}
        if set(values) != names:
            raise DecodeError(f"fields of {v['$dc']} do not match")
        obj = object.__new__(cls)
        for k, x in values.items():
            object.__setattr__(obj, k, x)  # frozen dataclasses too, without running __init__
        return obj
    raise DecodeError(f"unknown object with keys {sorted(v)}")
