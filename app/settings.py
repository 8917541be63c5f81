"""Service settings: command-line options override the environment, which overrides defaults.

Environment variables: ``RPDMP_DATA_DIR`` (demo store folder, default ``recordings``),
``RPDMP_HOST`` (default ``127.0.0.1``), ``RPDMP_PORT`` (default 8000), ``RPDMP_TOKEN`` (access
token; required to bind anything but a loopback address), ``RPDMP_MAX_UPLOAD_MB`` (default 256),
``RPDMP_VISER_PORT`` (3D viewer, default 8080), ``RPDMP_SIM`` (``0`` disables the simulation
service, e.g. for tests of the store and the API), ``RPDMP_VIEWER`` (``1`` starts the 3D viewer,
``0`` keeps it off; unset, it runs when the simulation does) and ``RPDMP_STATIC_DIR`` (the
browser pages, default ``static/`` beside the ``app`` package).
"""

from __future__ import annotations

import ipaddress
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
DEFAULT_VISER_PORT = 8080
DEFAULT_MAX_UPLOAD_MB = 256.0
DEFAULT_STATIC_DIR = Path(__file__).resolve().parent.parent / "static"


class SettingsError(ValueError):
    """A setting that is malformed or unsafe; the message names the variable."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class Settings:
    """Everything the service needs to start; immutable once built."""

    data_dir: Path = Path("recordings")
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    token: str | None = None
    max_upload_mb: float = DEFAULT_MAX_UPLOAD_MB
    viser_port: int = DEFAULT_VISER_PORT
    simulation: bool = True
    static_dir: Path = DEFAULT_STATIC_DIR
    #: the 3D viewer: True on, False off, None (default) on exactly when the simulation is
    viewer: bool | None = None

    @property
    def viewer_enabled(self) -> bool:
        """Whether the lifespan starts the 3D viewer (``viewer``, else ``simulation``)."""
        return self.simulation if self.viewer is None else self.viewer

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Read ``RPDMP_*`` variables from ``env`` (default ``os.environ``); ``overrides`` that
        are not ``None`` win (command-line options)."""
        env = os.environ if env is None else env
        values: dict[str, Any] = {}
        if "RPDMP_DATA_DIR" in env:
            values["data_dir"] = Path(env["RPDMP_DATA_DIR"])
        if "RPDMP_HOST" in env:
            values["host"] = env["RPDMP_HOST"]
        if "RPDMP_PORT" in env:
            values["port"] = _int(env["RPDMP_PORT"], "RPDMP_PORT")
        if env.get("RPDMP_TOKEN"):
            values["token"] = env["RPDMP_TOKEN"]
        if "RPDMP_MAX_UPLOAD_MB" in env:
            values["max_upload_mb"] = _float(env["RPDMP_MAX_UPLOAD_MB"], "RPDMP_MAX_UPLOAD_MB")
        if "RPDMP_VISER_PORT" in env:
            values["viser_port"] = _int(env["RPDMP_VISER_PORT"], "RPDMP_VISER_PORT")
        if "RPDMP_SIM" in env:
            values["simulation"] = _flag(env["RPDMP_SIM"])
        if env.get("RPDMP_VIEWER", "").strip():
            values["viewer"] = _flag(env["RPDMP_VIEWER"])
        if "RPDMP_STATIC_DIR" in env:
            values["static_dir"] = Path(env["RPDMP_STATIC_DIR"])
        names = {f.name for f in fields(cls)}
        unknown = set(overrides) - names
        if unknown:
            raise TypeError(f"unknown settings: {sorted(unknown)}")
        values.update({k: v for k, v in overrides.items() if v is not None})
        for key in ("data_dir", "static_dir"):
            if key in values:
                values[key] = Path(values[key])
        return cls(**values).validated()

    def validated(self) -> Settings:
        """Check ranges and the bind-address rule; return ``self``."""
        for name, port in (("port", self.port), ("viser_port", self.viser_port)):
            if not 0 <= port <= 65535:
                raise SettingsError(f"{name}: expected 0..65535, got {port}")
        if not self.max_upload_mb > 0:
            raise SettingsError(f"RPDMP_MAX_UPLOAD_MB: expected > 0, got {self.max_upload_mb}")
        if not is_loopback(self.host) and not self.token:
            raise SettingsError(
                f"refusing to bind {self.host} without an access token: set RPDMP_TOKEN "
                "(clients then send 'Authorization: Bearer <token>') or bind 127.0.0.1"
            )
        return self

    def with_(self, **changes: Any) -> Settings:
        return replace(self, **changes).validated()


def _flag(text: str) -> bool:
    """An on/off variable: ``0``, ``false`` and ``no`` are off, anything else on."""
    return text.strip().lower() not in ("0", "false", "no")


def _int(text: str, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise SettingsError(f"{name}: expected an integer, got {text!r}") from None


def _float(text: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise SettingsError(f"{name}: expected a number, got {text!r}") from None


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings from the environment (tests override the dependency)."""
    return Settings.from_env()
