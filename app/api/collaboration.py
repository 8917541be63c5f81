"""The collaboration state-to-action table: get it, replace it (validated by the library).

Both answers carry an ``ETag``; a PUT with ``If-Match`` is applied only when the table has not
changed since (otherwise 412), so editors working at once never lose an edit silently.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Response

from app.api.deps import StoreDep
from app.api.errors import InvalidInputError
from rpdmp.collaboration import CollaborationTable

router = APIRouter(prefix="/api/collaboration", tags=["collaboration"])

_ETAG = {
    "ETag": {"description": "version of the table, for If-Match", "schema": {"type": "string"}}
}


def _default() -> dict[str, Any]:
    table: dict[str, Any] = CollaborationTable.default().to_dict()
    return table


@router.get(
    "/table",
    summary="The state-to-action table",
    description="The stored table, or the library's default when none was stored. The `ETag` "
    "header identifies this version (send it back as `If-Match` with a PUT).",
    responses={
        200: {"headers": _ETAG},
        409: {"description": "the stored table is damaged (a PUT replaces it)"},
    },
)
def get_table(store: StoreDep, response: Response) -> dict[str, Any]:
    stored = store.get_table_with_etag()
    if stored is not None:
        table, etag = stored
    else:
        table = _default()
        etag = store.table_etag(table)
    response.headers["ETag"] = etag
    return table


@router.put(
    "/table",
    summary="Replace the state-to-action table",
    description="Validated by `rpdmp.collaboration.CollaborationTable.from_dict`; the stored "
    "form is its `to_dict()`. Returns the stored table with its new `ETag`. With `If-Match` "
    "(the ETag of a GET), the write happens only if nobody changed the table since: "
    "otherwise 412, and the client reads the table again and reapplies its edit.",
    responses={
        200: {"headers": _ETAG},
        412: {
            "description": "If-Match names an older version of the table",
            "content": {
                "application/json": {
                    "example": {"detail": "the collaboration table changed since it was read"}
                }
            },
        },
        422: {
            "description": "Not a valid table; the message names the row and field",
            "content": {"application/json": {"example": {"detail": "rows[0].action: ..."}}},
        },
    },
)
def put_table(
    store: StoreDep,
    response: Response,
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
    if_match: Annotated[
        str | None,
        Header(max_length=1000, description="ETag of the table this edit started from"),
    ] = None,
) -> dict[str, Any]:
    with InvalidInputError.from_library("table"):
        parsed = CollaborationTable.from_dict(table)
    canonical: dict[str, Any] = parsed.to_dict()
    response.headers["ETag"] = store.put_table(canonical, if_match=if_match, default=_default())
    return canonical
