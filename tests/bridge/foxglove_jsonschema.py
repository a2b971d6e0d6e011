"""A port of Foxglove's JSON-schema parser (the open Studio/Lichtblick code,
``packages/mcap-support/src/parseJsonSchema.ts``): what it accepts, the datatypes it builds, and
a check that a message fits those datatypes.

The rules, as in the TypeScript: the root and every nested schema are ``"type": "object"``; each
property is a ``oneOf`` of numeric ``const`` alternatives (an enum), or has a ``type`` among
boolean, string (``contentEncoding`` absent or ``base64``), number, integer, object (recursively)
and array, whose ``items`` is ONE schema of type boolean, string (no ``contentEncoding``), number,
integer or object. Anything else raises: ``$ref`` and untyped fields (no ``type``), ``"null"``,
lists of types, ``prefixItems`` tuples (``items: false``), arrays of arrays.
Integers are typed as in Lichtblick (``uint32`` with a non-negative minimum, else ``int32``; older
versions say ``float64`` or ``uint32``): what is accepted is the same in all of them.
"""
from __future__ import annotations


class UnsupportedSchema(ValueError):
    """A schema Foxglove's parser throws on; the message is the TypeScript's."""


def _integer_type(schema: dict) -> str:
    def non_negative(key):
        v = schema.get(key)
        return isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0
    return "uint32" if non_negative("minimum") or non_negative("exclusiveMinimum") else "int32"


def _json(v) -> str:
    import json
    return "undefined" if v is None else json.dumps(v)


def parse_json_schema(root: dict, root_type_name: str) -> dict[str, list[dict]]:
    """The datatypes (type name -> field definitions) Foxglove builds, or ``UnsupportedSchema``."""
    datatypes: dict[str, list[dict]] = {}

    def add_fields(schema, type_name: str, key_path: list[str]) -> None:
        if not isinstance(schema, dict) or schema.get("type") != "object":
            got = schema.get("type") if isinstance(schema, dict) else None
            raise UnsupportedSchema(f'Expected "type": "object" for schema {type_name}, got {_json(got)}')
        fields = []
        for name, field in (schema.get("properties") or {}).items():
            where = ".".join(key_path + [name])
            if not isinstance(field, dict):
                raise UnsupportedSchema(f"Unsupported type undefined for {where}")
            if isinstance(field.get("oneOf"), list):
                alts = field["oneOf"]
                if all(isinstance(a, dict) and isinstance(a.get("const"), (int, float))
                       and not isinstance(a.get("const"), bool) for a in alts):
                    fields += [{"name": a.get("title"), "type": "uint32", "isConstant": True, "value": a["const"]} for a in alts]
                    fields.append({"name": name, "type": "uint32"})
                    continue
                raise UnsupportedSchema(f"Unsupported type for {where}: oneOf alternatives must have number values")
            t = field.get("type")
            if t == "boolean":
                fields.append({"name": name, "type": "bool"})
            elif t == "string":
                enc = field.get("contentEncoding")
                if enc is None:
                    fields.append({"name": name, "type": "string"})
                elif enc == "base64":
                    fields.append({"name": name, "type": "uint8", "isArray": True})
                else:
                    raise UnsupportedSchema(f"Unsupported contentEncoding {_json(enc)} in {where}")
            elif t == "number":
                fields.append({"name": name, "type": "float64"})
            elif t == "integer":
                fields.append({"name": name, "type": _integer_type(field)})
            elif t == "object":
                nested = f"{type_name}.{name}"
                add_fields(field, nested, key_path + [name])
                fields.append({"name": name, "type": nested, "isComplex": True})
            elif t == "array":
                items = field.get("items")
                it = items.get("type") if isinstance(items, dict) else None
                if it == "boolean":
                    fields.append({"name": name, "type": "bool", "isArray": True})
                elif it == "string":
                    if items.get("contentEncoding") is not None:
                        raise UnsupportedSchema(
                            f"Unsupported contentEncoding {_json(items['contentEncoding'])} for array item {where}")
                    fields.append({"name": name, "type": "string", "isArray": True})
                elif it == "number":
                    fields.append({"name": name, "type": "float64", "isArray": True})
                elif it == "integer":
                    fields.append({"name": name, "type": _integer_type(items), "isArray": True})
                elif it == "object":
                    nested = f"{type_name}.{name}"
                    add_fields(items, nested, key_path + [name])
                    fields.append({"name": name, "type": nested, "isComplex": True, "isArray": True})
                else:
                    raise UnsupportedSchema(f"Unsupported type {_json(it)} for array item {where}")
            else:
                raise UnsupportedSchema(f"Unsupported type {_json(t)} for {where}")
        datatypes[type_name] = fields

    add_fields(root, root_type_name, [])
    return datatypes


_SCALARS = {
    "bool": lambda v: isinstance(v, bool),
    "string": lambda v: isinstance(v, str),
    "float64": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "int32": lambda v: isinstance(v, int) and not isinstance(v, bool) and -2**31 <= v < 2**31,
    "uint32": lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32,
    "uint8": lambda v: isinstance(v, str),  # base64 text before Foxglove's post-processing
}


def fits(value, datatypes: dict[str, list[dict]], type_name: str, path: str = "$") -> list[str]:
    """Where ``value`` disagrees with the datatypes: fields not declared, or of another type.

    Foxglove itself shows any JSON; this is what its panels and plots can address by name.
    Integers beyond 32 bits (``seq``) are reported only if they exceed 2^53.
    """
    errors = []
    if not isinstance(value, dict):
        return [f"{path}: expected an object"]
    fields = {f["name"]: f for f in datatypes[type_name] if not f.get("isConstant")}
    for key, v in value.items():
        f = fields.get(key)
        at = f"{path}.{key}"
        if f is None:
            errors.append(f"{at}: not in the schema")
            continue
        items = v if f.get("isArray") and f["type"] != "uint8" else [v]
        if f.get("isArray") and f["type"] != "uint8" and not isinstance(v, list):
            errors.append(f"{at}: expected an array")
            continue
        for i, item in enumerate(items):
            where = f"{at}[{i}]" if f.get("isArray") and f["type"] != "uint8" else at
            if f.get("isComplex"):
                errors += fits(item, datatypes, f["type"], where)
            elif f["type"] in ("int32", "uint32") and isinstance(item, int) and not isinstance(item, bool):
                if not (item >= 0 if f["type"] == "uint32" else True) or abs(item) > 2**53:
                    errors.append(f"{where}: {item} is not a {f['type']}")
            elif not _SCALARS[f["type"]](item):
                errors.append(f"{where}: {item!r} is not a {f['type']}")
    return errors
