"""Foxglove's well-known messages as the bridge writes them (protobuf), back in the JSON form of
Foxglove's published JSON Schemas (npm ``@foxglove/schemas``), and those schemas.

``Decoder`` builds message classes from a schema's FileDescriptorSet (what an MCAP schema record
or a WebSocket ``advertise`` carries) and turns a message into the JSON form: every field present
(proto3 defaults included), enums as numbers, ``google.protobuf.Timestamp``/``Duration`` as
``{sec, nsec}``, bytes as base64.

``published_schemas()`` returns ``{"foxglove.SceneUpdate": schema, ...}`` from ``@foxglove/schemas``
(installed with npm into ``.venv/npm`` when missing, read with node: the package ships them as a
JavaScript module). ``$FOOTFALL_FOXGLOVE_SCHEMAS`` may name a JSON file of that dict instead.
"""
from __future__ import annotations

import base64
import json
import os
import subprocess
from functools import lru_cache
from pathlib import Path

from google.protobuf import descriptor_pb2, descriptor_pool, duration_pb2, message_factory, timestamp_pb2
from google.protobuf.descriptor import FieldDescriptor

REPO = Path(__file__).resolve().parents[2]
NPM_PACKAGE = "@foxglove/schemas@2.1.0"
NPM_DIR = REPO / ".venv" / "npm"
SCHEMAS_JSON = NPM_DIR / "foxglove-jsonschema.json"


def install_published_schemas() -> Path:
    """Installs ``@foxglove/schemas`` and writes its JSON Schemas to one JSON file; returns it."""
    if not SCHEMAS_JSON.is_file():
        NPM_DIR.mkdir(parents=True, exist_ok=True)
        subprocess.run(["npm", "install", "--prefix", str(NPM_DIR), "--no-audit", "--no-fund", "--silent", NPM_PACKAGE],
                       check=True)
        script = ("const s = require(process.argv[1]); const out = {};"
                  "for (const v of Object.values(s)) if (v && v.title) out[v.title] = v;"
                  "process.stdout.write(JSON.stringify(out));")
        text = subprocess.run(["node", "-e", script, str(NPM_DIR / "node_modules/@foxglove/schemas/jsonschema")],
                              check=True, capture_output=True, text=True).stdout
        tmp = SCHEMAS_JSON.with_suffix(".tmp")
        tmp.write_text(text)
        tmp.replace(SCHEMAS_JSON)
    return SCHEMAS_JSON


@lru_cache(maxsize=None)
def published_schemas() -> dict[str, dict]:
    path = os.environ.get("FOOTFALL_FOXGLOVE_SCHEMAS")
    return json.loads(Path(path).read_text() if path else install_published_schemas().read_text())


_WKT_TIME = {"google.protobuf.Timestamp", "google.protobuf.Duration"}


class Decoder:
    """Message classes of one FileDescriptorSet; ``to_json(type_name, data)`` decodes."""

    def __init__(self, descriptor_set: bytes):
        fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
        self.pool = descriptor_pool.DescriptorPool()
        names = {f.name for f in fds.file}
        for wkt in (timestamp_pb2, duration_pb2):  # in case the set leaves them out
            if wkt.DESCRIPTOR.name not in names:
                proto = descriptor_pb2.FileDescriptorProto()
                wkt.DESCRIPTOR.CopyToProto(proto)
                self.pool.Add(proto)
        for f in fds.file:
            self.pool.Add(f)
        self.classes = {}

    def decode(self, type_name: str, data: bytes):
        cls = self.classes.get(type_name)
        if cls is None:
            cls = self.classes[type_name] = message_factory.GetMessageClass(self.pool.FindMessageTypeByName(type_name))
        return cls.FromString(data)

    def to_json(self, type_name: str, data: bytes) -> dict:
        return to_json(self.decode(type_name, data))


def to_json(msg) -> dict:
    """A protobuf message in the JSON form of Foxglove's JSON Schemas."""
    if msg.DESCRIPTOR.full_name in _WKT_TIME:
        return {"sec": msg.seconds, "nsec": msg.nanos}
    out = {}
    for field in msg.DESCRIPTOR.fields:
        value = getattr(msg, field.name)
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == FieldDescriptor.LABEL_REPEATED
        convert = _converter(field)
        out[field.name] = [convert(v) for v in value] if repeated else convert(value)
    return out


def _converter(field):
    if field.type == FieldDescriptor.TYPE_MESSAGE:
        return to_json
    if field.type == FieldDescriptor.TYPE_BYTES:
        return lambda v: base64.b64encode(v).decode()
    return lambda v: v
