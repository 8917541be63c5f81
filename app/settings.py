"""Service settings: command-line options override the environment, which overrides defaults.

One typed object (pydantic-settings), read once per process through :func:`get_settings`.
Environment variables: ``RPDMP_DATA_DIR`` (demo store folder, default the user's data folder
``$XDG_DATA_HOME/rpdmp``, else ``~/.local/share/rpdmp``: never the bundled ``recordings/``),
``RPDMP_HOST`` (default ``127.0.0.1``), ``RPDMP_PORT`` (default 8000), ``RPDMP_TOKEN`` (access
token; required to bind anything but a loopback address), ``RPDMP_MAX_UPLOAD_MB`` (default 256),
``RPDMP_VISER_PORT`` (the 3D viewer's internal loopback port, default 8080), ``RPDMP_SIM``
(``0`` disables the simulation service, e.g. for tests of the store and the API),
``RPDMP_VIEWER`` (``1`` starts the 3D viewer, ``0`` keeps it off; unset, it runs when the
simulation does), ``RPDMP_STATIC_DIR`` (the browser pages, default ``static/`` beside the
``app`` package), ``RPDMP_ALLOWED_HOSTS`` (comma-separated host names the server answers to
besides the loopback names and the bind address) and ``RPDMP_ALLOWED_ORIGINS``
(comma-separated origins, e.g. ``https://studio.example``, that may send state-changing
requests besides the server's own). ``RPDMP_HEAVY_WORKERS``: fits and rollouts run at once
(default the number of cores; one more is answered 503 with ``Retry-After``).
``RPDMP_WORK_PROCESSES``: ``1`` runs fits and rollouts in worker processes, as many as may
run at once (``rpdmp serve``'s default), ``0`` in the server's threads (``create_app``'s).
"""

from __future__ import annotations

import ipaddress
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any

from pydantic import AliasChoices, Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, EnvSettingsSource, NoDecode, SettingsConfigDict

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000
DEFAULT_VISER_PORT = 8080
DEFAULT_MAX_UPLOAD_MB = 256.0
DEFAULT_STATIC_DIR = Path(__file__).resolve().parent.parent / "static"

#: field -> environment variable (the public names)
ENV_NAMES = {
    "data_dir": "RPDMP_DATA_DIR",
    "host": "RPDMP_HOST",
    "port": "RPDMP_PORT",
    "token": "RPDMP_TOKEN",
    "max_upload_mb": "RPDMP_MAX_UPLOAD_MB",
    "viser_port": "RPDMP_VISER_PORT",
    "simulation": "RPDMP_SIM",
    "viewer": "RPDMP_VIEWER",
    "static_dir": "RPDMP_STATIC_DIR",
    "allowed_hosts": "RPDMP_ALLOWED_HOSTS",
    "allowed_origins": "RPDMP_ALLOWED_ORIGINS",
    "heavy_workers": "RPDMP_HEAVY_WORKERS",
    "work_processes": "RPDMP_WORK_PROCESSES",
}
_EXPECTED = {int: "an integer", float: "a number"}


def default_data_dir(env: Mapping[str, str] | None = None) -> Path:
    """The user's data folder for the studio: ``$XDG_DATA_HOME/rpdmp``, else
    ``~/.local/share/rpdmp`` (the XDG base directory default)."""
    env = os.environ if env is None else env
    base = env.get("XDG_DATA_HOME", "")
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".local" / "share"
    return root / "rpdmp"


class SettingsError(ValueError):
    """A setting that is malformed or unsafe; the message names the variable."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


#: the environment ``Settings`` read when not ``os.environ`` (see ``Settings.from_env``)
_ENV: ContextVar[Mapping[str, str] | None] = ContextVar("rpdmp_settings_env", default=None)


class _Env(EnvSettingsSource):
    """The environment source, reading the mapping ``Settings.from_env`` was given."""

    def _load_env_vars(self) -> Mapping[str, str | None]:
        # Built directly (``Settings(port=...)``), settings take only what they are given.
        env = _ENV.get() or {}
        return {k.lower(): v for k, v in env.items()}


@contextmanager
def _reading(env: Mapping[str, str] | None) -> Iterator[None]:
    token = _ENV.set(env)
    try:
        yield
    finally:
        _ENV.reset(token)


def _flag(text: Any) -> bool:
    """An on/off variable: ``0``, ``false`` and ``no`` are off, anything else on."""
    if isinstance(text, bool):
        return text
    return str(text).strip().lower() not in ("0", "false", "no")


def _names(value: Any) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, str):
        value = value.split(",")
    return tuple(str(v).strip().lower() for v in value if str(v).strip())


class Settings(BaseSettings):
    """Everything the service needs to start; immutable once built."""

    model_config = SettingsConfigDict(
        env_prefix="RPDMP_", frozen=True, extra="forbid", validate_default=False
    )

    data_dir: Path = Field(default_factory=default_data_dir)
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    token: str | None = None
    max_upload_mb: float = DEFAULT_MAX_UPLOAD_MB
    viser_port: int = DEFAULT_VISER_PORT
    #: RPDMP_SIM (the short public name)
    simulation: bool = Field(True, validation_alias=AliasChoices("simulation", "RPDMP_SIM"))
    static_dir: Path = DEFAULT_STATIC_DIR
    #: the 3D viewer: True on, False off, None (default) on exactly when the simulation is
    viewer: bool | None = None
    #: host names (lower case, no port) answered besides loopback names and the bind address
    allowed_hosts: Annotated[tuple[str, ...], NoDecode] = ()
    #: origins (scheme://host[:port]) allowed to send state-changing requests besides our own
    allowed_origins: Annotated[tuple[str, ...], NoDecode] = ()
    #: fits and rollouts at once; None: the number of cores this process may use
    heavy_workers: int | None = None
    #: fits run in worker processes (app.workpool) instead of the server's threads
    work_processes: bool = False

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: Any,
        env_settings: Any,
        dotenv_settings: Any,
        file_secret_settings: Any,
    ) -> tuple[Any, ...]:
        return (init_settings, _Env(settings_cls, env_prefix="RPDMP_"))

    @field_validator("token", mode="before")
    @classmethod
    def _empty_token(cls, v: Any) -> Any:
        return v or None

    @field_validator("simulation", mode="before")
    @classmethod
    def _sim_flag(cls, v: Any) -> bool:
        return _flag(v)

    @field_validator("work_processes", mode="before")
    @classmethod
    def _work_flag(cls, v: Any) -> bool:
        return _flag(v)

    @field_validator("viewer", mode="before")
    @classmethod
    def _viewer_flag(cls, v: Any) -> bool | None:
        if v is None or (isinstance(v, str) and not v.strip()):
            return None
        return _flag(v)

    @field_validator("allowed_hosts", mode="before")
    @classmethod
    def _host_list(cls, v: Any) -> tuple[str, ...]:
        return _names(v)

    @field_validator("allowed_origins", mode="before")
    @classmethod
    def _origin_list(cls, v: Any) -> tuple[str, ...]:
        return tuple(o.rstrip("/") for o in _names(v))

    @property
    def viewer_enabled(self) -> bool:
        """Whether the lifespan starts the 3D viewer (``viewer``, else ``simulation``)."""
        return self.simulation if self.viewer is None else self.viewer

    @property
    def heavy_slots(self) -> int:
        """Fits and rollouts allowed at once (``heavy_workers``, else the usable cores)."""
        if self.heavy_workers is not None:
            return self.heavy_workers
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # not on Linux
            return max(1, os.cpu_count() or 1)

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None, **overrides: Any) -> Settings:
        """Read ``RPDMP_*`` variables from ``env`` (default ``os.environ``); ``overrides`` that
        are not ``None`` win (command-line options)."""
        unknown = set(overrides) - set(cls.model_fields)
        if unknown:
            raise TypeError(f"unknown settings: {sorted(unknown)}")
        given = {k: v for k, v in overrides.items() if v is not None}
        with _reading(dict(os.environ) if env is None else env):
            try:
                settings = cls(**given)
            except ValidationError as exc:
                raise _settings_error(exc) from None
        return settings.validated()

    def validated(self) -> Settings:
        """Check ranges and the bind-address rule; return ``self``."""
        for name, port in (("port", self.port), ("viser_port", self.viser_port)):
            if not 0 <= port <= 65535:
                raise SettingsError(f"{name}: expected 0..65535, got {port}")
        if self.heavy_workers is not None and self.heavy_workers < 1:
            raise SettingsError(f"RPDMP_HEAVY_WORKERS: expected >= 1, got {self.heavy_workers}")
        if not self.max_upload_mb > 0:
            raise SettingsError(f"RPDMP_MAX_UPLOAD_MB: expected > 0, got {self.max_upload_mb}")
        if not is_loopback(self.host) and not self.token:
            raise SettingsError(
                f"refusing to bind {self.host} without an access token: set RPDMP_TOKEN "
                "(clients then send 'Authorization: Bearer <token>') or bind 127.0.0.1"
            )
        return self

    def with_(self, **changes: Any) -> Settings:
        return self.model_copy(update=changes).validated()


def _settings_error(exc: ValidationError) -> SettingsError:
    err = exc.errors()[0]
    field = str(err["loc"][0]) if err.get("loc") else ""
    name = ENV_NAMES.get(field, field)
    value = err.get("input")
    kind = {"int_parsing": int, "float_parsing": float}.get(str(err.get("type")))
    if kind is not None:
        return SettingsError(f"{name}: expected {_EXPECTED[kind]}, got {value!r}")
    return SettingsError(f"{name}: {err.get('msg')} (got {value!r})")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings from the environment (tests override the dependency)."""
    return Settings.from_env()
