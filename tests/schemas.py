"""Validating the JSON files smokeclean writes against the schemas it ships
(smokeclean/outputs/schemas/), with jsonschema (a test dependency only)."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

# File names of what smokeclean writes that follow a schema.
SCHEMA_FILES = ("*.report.json", "summary.json")


def registry():
    """Every shipped schema, by its $id (they refer to each other's definitions)."""
    from referencing import Registry, Resource

    folder = resources.files("smokeclean.outputs").joinpath("schemas")
    resources_ = [Resource.from_contents(json.loads(path.read_text()))
                  for path in folder.iterdir() if path.name.endswith(".json")]
    return Registry().with_resources((r.id(), r) for r in resources_)


def validate(document: dict) -> None:
    """Raise jsonschema.ValidationError unless ``document`` follows the schema its ``schema``
    field names (a document without one fails)."""
    from jsonschema import Draft202012Validator

    from smokeclean.outputs.schema import schema_document

    tag = document.get("schema")
    if not isinstance(tag, dict) or "name" not in tag:
        from jsonschema import ValidationError

        raise ValidationError(f"no schema field (keys: {sorted(document)[:8]}...)")
    validator = Draft202012Validator(schema_document(tag["name"]), registry=registry())
    validator.validate(document)


def written_documents(root: Path) -> list[Path]:
    """The reports and summaries under ``root`` (scratch folders of writes excluded)."""
    return sorted(path for pattern in SCHEMA_FILES for path in Path(root).rglob(pattern)
                  if ".tmp-" not in str(path))
