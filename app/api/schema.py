"""JSON Schemas of the studio's file formats (the model JSON, ``Skill.to_dict()``)."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

from fastapi import APIRouter, HTTPException, status

router = APIRouter(prefix="/api/schemas", tags=["schemas"])

#: schema name -> file in the ``rpdmp/schemas`` package folder
SCHEMAS = {"skill": "skill.schema.json"}


def load_schema(name: str) -> dict[str, Any]:
    """The JSON Schema ``name`` shipped with the library; KeyError/FileNotFoundError."""
    text = resources.files("rpdmp").joinpath("schemas", SCHEMAS[name]).read_text()
    schema: dict[str, Any] = json.loads(text)
    return schema


@router.get("", summary="Names of the served schemas")
def list_schemas() -> list[str]:
    return sorted(SCHEMAS)


@router.get(
    "/{name}",
    summary="A JSON Schema (e.g. `skill`: the model JSON)",
    responses={
        404: {
            "content": {
                "application/json": {"example": {"detail": "no schema 'x'; schemas: skill"}}
            }
        }
    },
)
def get_schema(name: str) -> dict[str, Any]:
    try:
        return load_schema(name)
    except (KeyError, FileNotFoundError) as exc:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, detail=f"no schema {name!r}; schemas: {', '.join(SCHEMAS)}"
        ) from exc
