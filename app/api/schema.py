"""JSON Schemas of the studio's documents: the model JSON (``Skill.to_dict()``) and the
collaboration table (``CollaborationTable.to_dict()``)."""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources
from typing import Any

from fastapi import APIRouter, HTTPException, status

router = APIRouter(prefix="/api/schemas", tags=["schemas"])


def _skill_schema() -> dict[str, Any]:
    text = resources.files("rpdmp").joinpath("schemas", "skill.schema.json").read_text()
    schema: dict[str, Any] = json.loads(text)
    return schema


def _table_schema() -> dict[str, Any]:
    from rpdmp.collaboration import CollaborationTable

    schema: dict[str, Any] = CollaborationTable.json_schema()
    return schema


#: schema name -> loader (the library owns every schema)
SCHEMAS: dict[str, Callable[[], dict[str, Any]]] = {
    "skill": _skill_schema,
    "collaboration_table": _table_schema,
}


@router.get("", summary="Names of the served schemas")
def list_schemas() -> list[str]:
    return sorted(SCHEMAS)


@router.get(
    "/{name}",
    summary="A JSON Schema: `skill` (the model JSON) or `collaboration_table`",
    responses={
        404: {
            "content": {
                "application/json": {
                    "example": {"detail": "no schema 'x'; schemas: collaboration_table, skill"}
                }
            }
        }
    },
)
def get_schema(name: str) -> dict[str, Any]:
    loader = SCHEMAS.get(name)
    if loader is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            detail=f"no schema {name!r}; schemas: {', '.join(sorted(SCHEMAS))}",
        )
    return loader()
