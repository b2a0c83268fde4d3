"""One config class per backend, chosen by its `type:` (a pydantic discriminated union).

cfg = backend_config({"type": "sitl", "autopilot": "px4"})
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter


class _Backend(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SimBackendConfig(_Backend):
    """The in-process MuJoCo dry-run."""

    type: Literal["sim"] = "sim"


class _Mavlink(_Backend):
    signing_key: bytes | None = Field(default=None, repr=False)  # MAVLink 2 signing; never printed
    require_signing: bool = False


class SitlBackendConfig(_Mavlink):
    """The sim behind a MAVLink bridge imitating `autopilot`, flown through the real driver (lockstep)."""

    type: Literal["sitl"] = "sitl"
    autopilot: Literal["px4", "ardupilot"]
    mavlink_out: str | None = None  # a copy of the stream, e.g. udpout:127.0.0.1:14551 (a GCS that watches)


class ArdupilotBackendConfig(_Mavlink):
    """The real ArduCopter SITL firmware flying the MuJoCo drone (lockstep)."""

    type: Literal["ardupilot"] = "ardupilot"
    sitl_path: str | None = None  # the arducopter binary; default $DRONEVLA_ARDUPILOT_SITL
    params: dict[str, float] | None = None
    position_source: Literal["gps", "mocap"] = "gps"


class MavlinkBackendConfig(_Mavlink):
    """A real vehicle on `connect`, in real time."""

    type: Literal["mavlink"] = "mavlink"
    connect: str
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"


BackendConfig = Annotated[
    SimBackendConfig | SitlBackendConfig | ArdupilotBackendConfig | MavlinkBackendConfig,
    Field(discriminator="type"),
]
BACKENDS = ("sim", "sitl", "ardupilot", "mavlink")
_ADAPTER: TypeAdapter[BackendConfig] = TypeAdapter(BackendConfig)


def backend_config(data: dict[str, Any]) -> BackendConfig:
    """The config `data["type"]` names, validated (pydantic.ValidationError if it does not fit)."""
    return _ADAPTER.validate_python(data)
