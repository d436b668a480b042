"""Config: TOML files validated section by section, `--set` overrides, one-line errors.

    cfg = load_config("config/default.toml", overrides=["policy.type=heuristic", "task.attempts=20"])

Every error names the file (or the `--set` that caused it), the dotted key and what is allowed.
The `world`, `gripper` and `policy` sections are validated by the model their `type` registers.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError

from adapters.core.config import AdapterConfig, CameraConfig, CellContext, StrictModel
from adapters.core.errors import ConfigError
from adapters.gripper_config import GripperConfig
from controller.config import registry
from controller.bus.config import BusConfig
from controller.config.cycle import CycleConfig
from controller.config.collect import CollectConfig
from controller.config.verify import VerifyConfig
from policies.config import PolicyConfig

# the shipped config files: config/ in the tree, package data in an installed wheel (setup.py)
CONFIG_DIR = Path(str(resources.files("controller.shipped_config")))
DEFAULT_CONFIG = CONFIG_DIR / "default.toml"
CELL_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"


class CellConfig(StrictModel):
    id: str = Field(default="cell0", pattern=CELL_ID_PATTERN)
    """Names the cell on the bus (`graspcell/<id>/...`): letters, digits, `-` and `_`."""
    seed: int = Field(default=0, ge=0, le=2**32 - 1)
    """Base seed; trial k of a run uses the scene seed `seed + k`."""


class TaskConfig(StrictModel):
    objects: str = "ycb_l1+ycb_l2"
    """Object set: toys, ycb_l1, ycb_l2, a `+` combination, or a path to a user's set."""
    num_objects: int = Field(default=10, ge=1, le=60)
    """Objects dropped into the bin for each trial."""
    attempts: int = Field(default=20, ge=1, le=1_000_000)
    """Attempt budget per trial."""
    trials: int = Field(default=1, ge=1, le=1_000_000)
    """Trials `graspcell run` runs (each a new scene, seed + 1); `--trials` sets it."""
    place: Literal["bin", "back"] = "bin"
    """Where a picked object goes: `bin` (the place bin) or `back` into the pick bin (collection)."""


class LogConfig(StrictModel):
    level: Literal["debug", "info", "warning", "error"] = "info"
    """The least severe log line written (each attempt is an `info` line)."""
    format: Literal["auto", "console", "json"] = "auto"
    """`auto`: human-readable on a terminal, JSON lines otherwise."""


STATIC_SECTIONS: dict[str, type[StrictModel]] = {
    "cell": CellConfig, "camera": CameraConfig, "task": TaskConfig, "cycle": CycleConfig,
    "verify": VerifyConfig, "bus": BusConfig, "log": LogConfig,
    "collect": CollectConfig,
}
ADAPTER_SECTIONS: dict[str, registry.Registry] = {
    "world": registry.worlds, "gripper": registry.grippers, "policy": registry.policies,
}
DEFAULT_TYPES = {"world": "scripted", "gripper": "scripted", "policy": "scripted"}


@dataclass(frozen=True)
class Config:
    cell: CellConfig
    world: AdapterConfig        # the model its `type` registers (e.g. PybulletWorldConfig)
    gripper: GripperConfig
    policy: PolicyConfig
    camera: CameraConfig
    task: TaskConfig
    cycle: CycleConfig
    verify: VerifyConfig
    bus: BusConfig
    log: LogConfig
    collect: CollectConfig = field(default_factory=CollectConfig)
    source: str = "<defaults>"
    overrides: tuple[str, ...] = field(default=())
    given: frozenset[str] = field(default=frozenset())
    """The dotted keys a file, a `--set` or a job gave a value (the rest are their defaults)."""

    @property
    def context(self) -> CellContext:
        """What the world, gripper and policy are built with beside their own section."""
        return CellContext(seed=self.cell.seed, camera=self.camera, objects=self.task.objects,
                           num_objects=self.task.num_objects)

    def to_dict(self) -> dict[str, Any]:
        """The resolved config, every default filled in: what is saved beside every output."""
        names = list(STATIC_SECTIONS) + list(ADAPTER_SECTIONS)
        return {name: getattr(self, name).model_dump(mode="json") for name in sorted(names)}

    def to_toml(self) -> str:
        return dump_toml(self.to_dict())

    def replace(self, **sections: Any) -> "Config":
        values = {name: getattr(self, name) for name in self.__dataclass_fields__}
        values.update(sections)
        return Config(**values)

    def is_given(self, key: str) -> bool:
        """Whether `section.key` was given a value (by the file, a `--set` or a job), not defaulted."""
        return key in self.given

    def derive(self, changes: dict[str, dict[str, Any]], source: str | None = None) -> "Config":
        """This config with some keys changed, validated again like a file; the `--set` overrides stay
        recorded, and the changed keys count as given. A change of a section's `type` retypes it as
        `--set` does (`retype`). The one way a job, a hot swap or a bus command changes a config."""
        raw = self.to_dict()
        for section, values in changes.items():
            body = raw[section]
            if "type" in values and section in ADAPTER_SECTIONS:
                body = retype(section, body, values["type"])
            raw[section] = {**body, **values}
        changed = {f"{s}.{k}" for s, values in changes.items() for k in values}
        derived = build_config(raw, source or self.source)
        return derived.replace(overrides=self.overrides, given=self.given | changed)


# ---------------------------------------------------------------- loading


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    source = str(path) if path is not None else str(DEFAULT_CONFIG)
    raw = read_toml(Path(source))
    overridden: dict[str, str] = {}
    for text in overrides:
        key, value = parse_override(text)
        section, _, field_name = key.partition(".")
        if field_name == "type" and section in ADAPTER_SECTIONS and isinstance(raw.get(section), dict) \
                and isinstance(value, str):
            keep = {k.partition(".")[2] for k in overridden if k.startswith(section + ".")}
            try:
                raw[section] = retype(section, raw[section], value, keep)
            except ConfigError:
                pass  # an unknown type is reported by build_config, naming the --set
        set_dotted(raw, key, value, text)
        overridden[key] = text
    return build_config(raw, source, overridden)


def retype(section: str, body: dict[str, Any], new_type: str, keep: set[str] | frozenset[str] = frozenset()) -> dict[str, Any]:
    """The body of an adapter section (`world`, `gripper`, `policy`) after a change of its `type`:
    the keys the new type also has are kept (a model path, a force limit), the old type's others do
    not apply and are dropped, except those in `keep` (given with `--set`, so reported if wrong).
    The one retyping rule: `--set`, `Config.derive`, the hot swaps and the bus's policy command.
    ConfigError for a type the registry does not know."""
    if body.get("type", DEFAULT_TYPES[section]) == new_type:
        return dict(body)
    allowed = ADAPTER_SECTIONS[section].config_model(new_type).model_fields
    return {**{k: v for k, v in body.items() if (k in allowed or k in keep) and k != "type"}, "type": new_type}


def read_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(_read_bounded(path).decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {_shown(exc)}") from None
    except RecursionError:   # tomllib recurses per nested array or inline table
        raise ConfigError(f"{path}: not valid TOML: values nested too deep") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None


MAX_CONFIG_BYTES = 4 << 20   # a cell's config is a few KiB


def _read_bounded(path: Path) -> bytes:
    """The file's bytes if it is a regular file of at most MAX_CONFIG_BYTES; ConfigError otherwise
    (a FIFO is refused, not waited on; /dev/zero is not read for ever)."""
    from adapters.core.files import read_regular

    return read_regular(path, MAX_CONFIG_BYTES, ConfigError)


def _shown(text: Any) -> str:
    """A user's key or `--set` text for a one-line message: control characters (newlines) escaped."""
    text = str(text)
    return text if text.isprintable() else repr(text)[1:-1]


def parse_override(text: str) -> tuple[str, Any]:
    """`section.key=value`; the value is read as TOML, a bare word as a string."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")) or "." not in key:
        raise ConfigError(f"--set {_shown(text)}: expected section.key=value, e.g. --set task.attempts=20")
    try:
        return key, tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value.strip()
    except RecursionError:   # tomllib recurses per nested array or inline table
        raise ConfigError(f"--set {_shown(text)[:80]}: value nested too deep") from None


def set_dotted(raw: dict[str, Any], key: str, value: Any, origin: str) -> None:
    node = raw
    parts = key.split(".")
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"--set {_shown(origin)}: '{_shown(part)}' is a value, not a section")
        node = child
    node[parts[-1]] = value


def build_config(raw: dict[str, Any], source: str, overridden: dict[str, str] | None = None) -> Config:
    overridden = overridden or {}
    known = list(STATIC_SECTIONS) + list(ADAPTER_SECTIONS)
    for name, value in raw.items():
        if name not in known:
            raise ConfigError(_where(source, overridden, name) + f"{_shown(name)}: unknown section; allowed: {', '.join(known)}")
        if not isinstance(value, dict):
            raise ConfigError(_where(source, overridden, name) + f"{_shown(name)}: must be a table [{_shown(name)}], got {type(value).__name__}")
    sections: dict[str, Any] = {}
    for name, model in STATIC_SECTIONS.items():
        sections[name] = _validate(model, raw.get(name, {}), name, source, overridden)
    for name, reg in ADAPTER_SECTIONS.items():
        body = dict(raw.get(name, {}))
        body.setdefault("type", DEFAULT_TYPES[name])
        if not isinstance(body["type"], str):
            raise ConfigError(_where(source, overridden, f"{name}.type") + f"{name}.type: must be a string; known: {', '.join(reg.names())}")
        try:
            model = reg.config_model(body["type"])
        except ConfigError as exc:
            raise type(exc)(_where(source, overridden, f"{name}.type") + str(exc)) from None
        sections[name] = _validate(model, body, name, source, overridden)
    given = frozenset(f"{name}.{key}" for name, body in raw.items() for key in body)
    camera, collect = sections["camera"], sections["collect"]
    if camera.render == "roi" and collect.crop_px > 2 * camera.roi_margin_px:
        raise ConfigError(_where(source, overridden, "camera.roi_margin_px") +
                          f"camera.roi_margin_px: {camera.roi_margin_px} is less than half of collect.crop_px "
                          f"({collect.crop_px}): crops near the bin walls would reach past the rendered region "
                          "(raise it, or camera.render = \"full\")")
    return Config(**sections, source=source, overrides=tuple(overridden.values()), given=given)


def _validate(model: type[BaseModel], body: dict[str, Any], section: str, source: str, overridden: dict[str, str]):
    try:
        return model.model_validate(body)
    except ValidationError as exc:
        raise ConfigError(_describe(exc, model, section, source, overridden)) from None


def _describe(exc: ValidationError, model: type[BaseModel], section: str, source: str,
              overridden: dict[str, str]) -> str:
    err = exc.errors(include_url=False)[0]
    loc = [str(p) for p in err["loc"]]
    key = _shown(".".join([section, *loc]))
    where = _where(source, overridden, key)
    if err["type"] == "extra_forbidden":
        allowed = _allowed_keys(model, loc[:-1])
        return f"{where}{key}: unknown key; allowed: {', '.join(allowed)}"
    got = err.get("input")
    got_text = f" (got {got!r})" if not isinstance(got, dict) and got is not None else ""
    return f"{where}{key}: {_shown(err['msg'].rstrip('.'))}{got_text}"


def _allowed_keys(model: type[BaseModel], path: list[str]) -> list[str]:
    for part in path:
        info = model.model_fields.get(part)
        ann = getattr(info, "annotation", None)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            break
    return sorted(model.model_fields)


def _where(source: str, overridden: dict[str, str], key: str) -> str:
    for okey, text in overridden.items():
        if key == okey or key.startswith(okey + ".") or okey.startswith(key + "."):
            return f"--set {_shown(text)}: "
    return f"{source}: "


# ---------------------------------------------------------------- writing


def dump_toml(data: dict[str, Any]) -> str:
    """TOML text of a resolved config (tables of scalars, lists and sub-tables)."""
    lines: list[str] = []

    def emit(prefix: str, table: dict[str, Any]) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        tables = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix:
            lines.append(f"[{prefix}]")
        for key, value in scalars.items():
            if value is None:
                continue  # TOML has no null: an absent key means the default
            lines.append(f"{key} = {_toml_value(value)}")
        if prefix:
            lines.append("")
        for key, value in tables.items():
            emit(f"{prefix}.{key}" if prefix else key, value)

    emit("", data)
    return "\n".join(lines).rstrip() + "\n"


def _toml_value(value: Any) -> str:
    import json

    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")
