"""Browser sign-in: ``POST /api/session`` trades the token for an HttpOnly session cookie."""

from __future__ import annotations

import secrets
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response, status
from pydantic import BaseModel, Field

from app.api.deps import SettingsDep, session_secret
from app.api.security import SESSION_COOKIE, SESSION_MAX_AGE_S, served_over_tls, session_value

router = APIRouter(prefix="/api/session", tags=["session"])


class SignIn(BaseModel):
    token: str = Field(max_length=4096, description="the server's RPDMP_TOKEN")


class SessionState(BaseModel):
    auth_required: bool = Field(description="whether the server needs a token at all")
    signed_in: bool


@router.post(
    "",
    response_model=SessionState,
    summary="Sign in: set the session cookie",
    description="Checks `token` against RPDMP_TOKEN and sets the `rpdmp_session` cookie "
    "(HttpOnly, SameSite=Strict, Path=/, Max-Age 12 h, Secure over HTTPS or behind a TLS proxy "
    "on this machine), which then authorises /api and /viewer/ like the Bearer header until "
    "it expires or the server restarts. Without a configured token it only reports that none "
    "is needed.",
    responses={401: {"description": "wrong token"}},
)
def sign_in(
    body: SignIn, settings: SettingsDep, request: Request, response: Response
) -> dict[str, Any]:
    if not settings.token:
        return {"auth_required": False, "signed_in": True}
    if not secrets.compare_digest(body.token.encode(), settings.token.encode()):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail="invalid access token")
    response.set_cookie(
        SESSION_COOKIE,
        session_value(settings.token, session_secret(request.app)),
        max_age=SESSION_MAX_AGE_S,
        httponly=True,
        samesite="strict",
        path="/",
        secure=served_over_tls(
            request.url.scheme,
            request.headers.get("x-forwarded-proto"),
            request.client.host if request.client else None,
        ),
    )
    return {"auth_required": True, "signed_in": True}


@router.delete(
    "",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Sign out: clear the session cookie",
)
def sign_out() -> Response:
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict")
    return response
