"""Access to ``msg_schemas/``: the interface description and the JSON Schemas.

The nodes validate every JSON document they send (the ``message`` of the Trigger
services) against its schema at run time, with :func:`validate`, a small validator of
the JSON Schema subset the files use (no third-party dependency at run time; the
tests cross-check it against the ``jsonschema`` package).

The folder is looked up, in order, at ``$TRAILER_PLANNER_SCHEMA_DIR``, beside the
source tree (a checkout, an editable or a colcon symlink install: the files being
edited, not the copies an install made), in the package's ament share directory and
under ``<sys.prefix>/share/trailer_planner_ros/msg_schemas`` (a pip install).
"""

from __future__ import annotations

import functools
import json
import math
import os
from pathlib import Path
import sys
from typing import Any, Optional

__all__ = ['schema_dir', 'load', 'interfaces', 'validate', 'SchemaError']

PACKAGE = 'trailer_planner_ros'


class SchemaError(ValueError):
    """A document does not match its JSON Schema (the message gives the JSON path)."""


def _candidates() -> list:
    found = []
    env = os.environ.get('TRAILER_PLANNER_SCHEMA_DIR')
    if env:
        found.append(Path(env))
    found.append(Path(__file__).resolve().parent.parent / 'msg_schemas')
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(Path(get_package_share_directory(PACKAGE)) / 'msg_schemas')
    except Exception:  # not in an ament index (pip install, source tree)
        pass
    found.append(Path(sys.prefix) / 'share' / PACKAGE / 'msg_schemas')
    return found


@functools.lru_cache(maxsize=1)
def schema_dir() -> Path:
    """Return the msg_schemas folder.

    Raises
    ------
    FileNotFoundError
        None of the candidate folders holds ``interfaces.json``.
    """
    candidates = _candidates()
    for folder in candidates:
        if (folder / 'interfaces.json').is_file():
            return folder
    raise FileNotFoundError('msg_schemas/interfaces.json not found in any of '
                            + ', '.join(str(c) for c in candidates))


@functools.lru_cache(maxsize=None)
def load(name: str) -> dict:
    """Load one JSON file of msg_schemas/ by file name."""
    with open(schema_dir() / name, encoding='utf-8') as handle:
        return json.load(handle)


def interfaces() -> dict:
    """Return the interface description ``interfaces.json``."""
    return load('interfaces.json')


_JSON_TYPES = {
    'object': lambda v: isinstance(v, dict),
    'array': lambda v: isinstance(v, list),
    'string': lambda v: isinstance(v, str),
    'number': lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    'integer': lambda v: (isinstance(v, int) and not isinstance(v, bool)) or (
        isinstance(v, float) and v.is_integer()),
    'boolean': lambda v: isinstance(v, bool),
    'null': lambda v: v is None,
}


def validate(document: Any, schema: dict | str, root: Optional[dict] = None,
             path: str = '$') -> None:
    """Check ``document`` against a JSON Schema (the subset used in msg_schemas/).

    Supported keywords: ``type``, ``enum``, ``const``, ``properties``, ``required``,
    ``additionalProperties`` (boolean), ``items``, ``minItems``, ``maxItems``,
    ``minimum``, ``maximum``, ``exclusiveMinimum``, ``minLength`` and local ``$ref``
    (``#/$defs/...``). Numbers must be finite (JSON has no NaN).

    Parameters
    ----------
    document : object
        Parsed JSON.
    schema : dict or str
        The schema, or the file name of one in msg_schemas/.
    root, path
        Internal: the schema holding ``$defs`` and the JSON path for messages.

    Raises
    ------
    SchemaError
        With the JSON path and what is wrong.
    """
    if isinstance(schema, str):
        schema = load(schema)
    root = schema if root is None else root
    if '$ref' in schema:
        ref = schema['$ref']
        if not ref.startswith('#/$defs/'):
            raise SchemaError(f'{path}: unsupported $ref {ref!r}')
        validate(document, root['$defs'][ref[len('#/$defs/'):]], root, path)
    if isinstance(document, float) and not math.isfinite(document):
        raise SchemaError(f'{path}: {document!r} is not a finite number')
    expected = schema.get('type')
    if expected is not None:
        kinds = expected if isinstance(expected, list) else [expected]
        if not any(_JSON_TYPES[k](document) for k in kinds):
            raise SchemaError(f'{path}: expected {"/".join(kinds)}, got '
                              f'{type(document).__name__} {document!r:.80}')
    if 'enum' in schema and document not in schema['enum']:
        raise SchemaError(f'{path}: {document!r} is not one of {schema["enum"]}')
    if 'const' in schema and document != schema['const']:
        raise SchemaError(f'{path}: expected {schema["const"]!r}, got {document!r}')
    if _JSON_TYPES['number'](document):
        if 'minimum' in schema and document < schema['minimum']:
            raise SchemaError(f'{path}: {document} < minimum {schema["minimum"]}')
        if 'maximum' in schema and document > schema['maximum']:
            raise SchemaError(f'{path}: {document} > maximum {schema["maximum"]}')
        if 'exclusiveMinimum' in schema and document <= schema['exclusiveMinimum']:
            raise SchemaError(f'{path}: {document} <= exclusiveMinimum '
                              f'{schema["exclusiveMinimum"]}')
    if isinstance(document, str) and len(document) < schema.get('minLength', 0):
        raise SchemaError(f'{path}: string shorter than {schema["minLength"]}')
    if isinstance(document, list):
        if len(document) < schema.get('minItems', 0):
            raise SchemaError(f'{path}: {len(document)} items < minItems {schema["minItems"]}')
        if 'maxItems' in schema and len(document) > schema['maxItems']:
            raise SchemaError(f'{path}: {len(document)} items > maxItems {schema["maxItems"]}')
        if 'items' in schema:
            for i, item in enumerate(document):
                validate(item, schema['items'], root, f'{path}[{i}]')
    if isinstance(document, dict):
        for key in schema.get('required', ()):
            if key not in document:
                raise SchemaError(f'{path}: missing required property {key!r}')
        properties = schema.get('properties', {})
        for key, value in document.items():
            if key in properties:
                validate(value, properties[key], root, f'{path}.{key}')
            elif schema.get('additionalProperties', True) is False:
                raise SchemaError(f'{path}: unexpected property {key!r}')
