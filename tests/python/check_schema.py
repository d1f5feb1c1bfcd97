#!/usr/bin/python3
"""Validates each spec file against the nmpcgen JSON Schema (draft-07); also checks that the schema
rejects a few broken specs, so the check can fail.  check_schema.py SCHEMA SPEC..."""
import copy
import json
import sys

import jsonschema

schema = json.load(open(sys.argv[1]))
jsonschema.Draft7Validator.check_schema(schema)
validator = jsonschema.Draft7Validator(schema)
bad = 0
first = None
for path in sys.argv[2:]:
    spec = json.load(open(path))
    first = first or spec
    errors = sorted(validator.iter_errors(spec), key=lambda e: list(e.path))
    for e in errors:
        print(f"{path}: {'/'.join(map(str, e.path))}: {e.message}")
    bad += bool(errors)
    if not errors:
        print(f"{path}: valid")
# The schema must not accept everything.
broken = []
s = copy.deepcopy(first); s["unknown_field"] = 1; broken.append(("unknown field", s))
s = copy.deepcopy(first); s["network"]["layers"][0]["activation"] = "swish"; broken.append(("unknown activation", s))
s = copy.deepcopy(first); s["name"] = "2x"; broken.append(("bad name", s))
s = copy.deepcopy(first); del s["network"]["input_scaling"]; broken.append(("missing scaling", s))
for what, s in broken:
    if validator.is_valid(s):
        print(f"schema accepts a spec with {what}")
        bad += 1
sys.exit(1 if bad else 0)
