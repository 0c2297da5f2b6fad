"""The check every test of a --json makes: the document validates against
the committed JSON Schema (cell/cli/result.schema.json) and is the named
command's."""

import json
from pathlib import Path

import jsonschema

from cell.cli.results import SCHEMA_NAME, SCHEMA_VERSION, load_schema


def check_result(path, command):
    """The document at `path`, validated (jsonschema.ValidationError if it
    does not) and checked to be `command`'s (AssertionError if not)."""
    document = json.loads(Path(path).read_text())
    jsonschema.validate(document, load_schema())
    if document["schema"] != {"name": SCHEMA_NAME,
                              "version": SCHEMA_VERSION}:
        raise AssertionError(f"{path}: schema {document['schema']}")
    if document["command"] != command:
        raise AssertionError(f"{path}: a {document['command']!r} document, "
                             f"not {command!r}'s")
    return document
