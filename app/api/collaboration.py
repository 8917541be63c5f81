"""The collaboration state-to-action table: get it, replace it (validated by the library)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException, status

from app.api.deps import StoreDep
from rpdmp.collaboration import CollaborationTable

router = APIRouter(prefix="/api/collaboration", tags=["collaboration"])


@router.get(
    "/table",
    summary="The state-to-action table",
    description="The stored table, or the library's default when none was stored.",
)
def get_table(store: StoreDep) -> dict[str, Any]:
    stored = store.get_table()
    if stored is not None:
        return stored
    table: dict[str, Any] = CollaborationTable.default().to_dict()
    return table


@router.put(
    "/table",
    summary="Replace the state-to-action table",
    description="Validated by `rpdmp.collaboration.CollaborationTable.from_dict`; the stored "
    "form is its `to_dict()`. Returns the stored table.",
    responses={
        422: {
            "description": "Not a valid table; the message names the row and field",
            "content": {"application/json": {"example": {"detail": "rows[0].action: ..."}}},
        }
    },
)
def put_table(
    store: StoreDep,
    table: Annotated[
        dict[str, Any],
        Body(
            description="A table as `CollaborationTable.to_dict()` writes it",
            openapi_examples={
                "default": {
                    "summary": "the library's default table",
                    "value": CollaborationTable.default().to_dict(),
                }
            },
        ),
    ],
) -> dict[str, Any]:
    try:
        parsed = CollaborationTable.from_dict(table)
    except (ValueError, TypeError, KeyError) as exc:
        detail = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=detail) from exc
    canonical: dict[str, Any] = parsed.to_dict()
    store.put_table(canonical)
    return canonical
