"""The versioned schemas of the JSON files smokeclean writes: every report and summary carries
``"schema": {"name": NAME, "version": VERSION}``, and the JSON Schema describing it ships in the
package (``smokeclean/outputs/schemas/NAME.json``; the fields are described in
``docs/reports.md``).

A version changes when a field is renamed, removed or changes meaning; adding a field adds it to
the schema file in the same change. Validating needs the ``jsonschema`` package, which
smokeclean itself does not need (the test extra installs it).
"""

from __future__ import annotations

import json
from importlib import resources

SCAN_REPORT = "smokeclean-scan-report"
MAP_REPORT = "smokeclean-map-report"
CARVE_REPORT = "smokeclean-carve-report"
BATCH_SUMMARY = "smokeclean-batch-summary"

VERSIONS = {SCAN_REPORT: 1, MAP_REPORT: 1, CARVE_REPORT: 1, BATCH_SUMMARY: 1}


def schema_tag(name: str) -> dict:
    """The ``schema`` field of a file following schema ``name``: its name and version."""
    return {"name": name, "version": VERSIONS[name]}


def schema_document(name: str) -> dict:
    """The JSON Schema of ``name``, as shipped in the package."""
    text = resources.files("smokeclean.outputs").joinpath("schemas", f"{name}.json").read_text()
    return json.loads(text)
