"""The `tf.train.Example` wire format, without TensorFlow.

The message classes are built at import time from a `FileDescriptorProto` written out below in Python,
rather than from generated `example_pb2.py` files: there is no protoc step to run or keep in sync, and the
schema (five tiny messages, frozen since TensorFlow 1.0) is readable right here. They live in a private
`DescriptorPool`, not the default one, so they never clash with another library that registered its own
copy of `tensorflow.Example` (TensorFlow, TensorBoard's compat protos).

    message BytesList { repeated bytes value = 1; }
    message FloatList { repeated float value = 1 [packed = true]; }
    message Int64List { repeated int64 value = 1 [packed = true]; }
    message Feature   { oneof kind { BytesList bytes_list = 1; FloatList float_list = 2; Int64List int64_list = 3; } }
    message Features  { map<string, Feature> feature = 1; }
    message Example   { Features features = 1; }
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError

_F = descriptor_pb2.FieldDescriptorProto


def _file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(name="tensorflow/core/example/example.proto", package="tensorflow")
    fdp.syntax = "proto3"  # proto3: repeated scalars are packed by default, as TensorFlow writes them

    def message(name: str, *fields: tuple[str, int, int, int, str | None]) -> descriptor_pb2.DescriptorProto:
        msg = fdp.message_type.add(name=name)
        for field_name, number, label, type_, type_name in fields:
            field = msg.field.add(name=field_name, number=number, label=label, type=type_)
            if type_name:
                field.type_name = type_name
        return msg

    rep, opt = _F.LABEL_REPEATED, _F.LABEL_OPTIONAL
    message("BytesList", ("value", 1, rep, _F.TYPE_BYTES, None))
    message("FloatList", ("value", 1, rep, _F.TYPE_FLOAT, None))
    message("Int64List", ("value", 1, rep, _F.TYPE_INT64, None))
    feature = message(
        "Feature",
        ("bytes_list", 1, opt, _F.TYPE_MESSAGE, ".tensorflow.BytesList"),
        ("float_list", 2, opt, _F.TYPE_MESSAGE, ".tensorflow.FloatList"),
        ("int64_list", 3, opt, _F.TYPE_MESSAGE, ".tensorflow.Int64List"),
    )
    feature.oneof_decl.add(name="kind")
    for field in feature.field:
        field.oneof_index = 0
    features = message("Features", ("feature", 1, rep, _F.TYPE_MESSAGE, ".tensorflow.Features.FeatureEntry"))
    # A proto map field is a repeated nested `<Name>Entry` message flagged map_entry.
    entry = features.nested_type.add(name="FeatureEntry")
    entry.options.map_entry = True
    entry.field.add(name="key", number=1, label=opt, type=_F.TYPE_STRING)
    entry.field.add(name="value", number=2, label=opt, type=_F.TYPE_MESSAGE, type_name=".tensorflow.Feature")
    message("Example", ("features", 1, opt, _F.TYPE_MESSAGE, ".tensorflow.Features"))
    return fdp


_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_file_descriptor())
Example = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.Example"))
Feature = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.Feature"))
Features = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.Features"))
BytesList = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.BytesList"))
FloatList = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.FloatList"))
Int64List = message_factory.GetMessageClass(_POOL.FindMessageTypeByName("tensorflow.Int64List"))

# Feature kind (the oneof case) -> numpy dtype of its values (None: a list of bytes).
KIND_DTYPES: dict[str, np.dtype | None] = {
    "bytes_list": None,
    "float_list": np.dtype(np.float32),
    "int64_list": np.dtype(np.int64),
}


def parse_example(payload: bytes):
    """Parse `payload` as a `tf.train.Example`; raises `google.protobuf.message.DecodeError` if it is not one.

    Returns the message; read features with `feature_values`. Values are converted lazily, per key, so
    the features a conversion does not use (RT-1's 512-d language embeddings) cost only the parse.
    """
    example = Example()
    example.ParseFromString(payload)
    return example


def feature_kind(example, key: str) -> str | None:
    """The oneof case of feature `key` (``bytes_list``, ``float_list``, ``int64_list``), None if absent or empty."""
    feature_map = example.features.feature
    if key not in feature_map:
        return None
    return feature_map[key].WhichOneof("kind")


def feature_values(example, key: str) -> np.ndarray | list[bytes]:
    """Values of feature `key`: float32 / int64 array of shape (N,), or a list of N bytes. KeyError if absent."""
    feature_map = example.features.feature
    if key not in feature_map:  # indexing a proto map would insert the key
        raise KeyError(key)
    feature = feature_map[key]
    kind = feature.WhichOneof("kind")
    if kind is None:
        return np.zeros((0,), dtype=np.float32)
    values = getattr(feature, kind).value
    dtype = KIND_DTYPES[kind]
    return list(values) if dtype is None else np.asarray(values, dtype=dtype)


def make_example(features: Mapping[str, Sequence[bytes] | Sequence[float] | Sequence[int] | np.ndarray]) -> bytes:
    """Serialize {key: values} as a `tf.train.Example` (for fixtures). bytes -> bytes_list, floats -> float_list,
    ints and bools -> int64_list; a numpy array is flattened."""
    example = Example()
    for key, values in features.items():
        feature = example.features.feature[key]
        if isinstance(values, np.ndarray):
            values = values.reshape(-1)
            if values.dtype.kind == "f":
                feature.float_list.value.extend(values.astype(np.float32).tolist())
            else:
                feature.int64_list.value.extend(values.astype(np.int64).tolist())
            continue
        values = list(values)
        if values and isinstance(values[0], (bytes, str)):
            feature.bytes_list.value.extend(v.encode() if isinstance(v, str) else v for v in values)
        elif values and isinstance(values[0], float):
            feature.float_list.value.extend(values)
        else:
            feature.int64_list.value.extend(int(v) for v in values)
    return example.SerializeToString()


__all__ = [
    "BytesList",
    "DecodeError",
    "Example",
    "Feature",
    "Features",
    "FloatList",
    "Int64List",
    "feature_kind",
    "feature_values",
    "make_example",
    "parse_example",
]
