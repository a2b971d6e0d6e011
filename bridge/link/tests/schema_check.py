"""Validate JSON payloads against the Footfall schemas with the `jsonschema` package.

Usage: schema_check.py SCHEMA_DIR CASES_JSON
CASES_JSON is a list of {"schema": NAME, "payload": TEXT}; prints a JSON list of
{"valid": bool, "error": str|null}, one per case. Every schema is checked as draft 2020-12 first.
"""
import json
import pathlib
import sys

from jsonschema import Draft202012Validator


def main() -> None:
    schema_dir, cases_path = pathlib.Path(sys.argv[1]), sys.argv[2]
    validators = {}
    for path in sorted(schema_dir.glob("*.schema.json")):
        schema = json.loads(path.read_text())
        Draft202012Validator.check_schema(schema)
        validators[path.name.removesuffix(".schema.json")] = Draft202012Validator(schema)
    out = []
    for case in json.loads(pathlib.Path(cases_path).read_text()):
        error = None
        try:
            payload = json.loads(case["payload"])
            error = next((e.message for e in validators[case["schema"]].iter_errors(payload)), None)
        except ValueError as e:
            error = f"not JSON: {e}"
        out.append({"valid": error is None, "error": error})
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
