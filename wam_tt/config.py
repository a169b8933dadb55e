"""Typed, validated configuration of a trial.

The configuration is a tree of frozen dataclasses. Its defaults are the source of truth; `configs/default.toml`
spells them out for users (a test keeps the two equal). A configuration is read from TOML, patched by
``--set key=value`` overrides, validated as a whole, and saved with results (`to_toml`) so that every result can
be reproduced from (config, seed).

Every problem (unknown key, wrong type, value out of range, unreadable file) raises `ConfigError` with one line
that names the key or file; the command line turns it into exit status 2.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints


class ConfigError(ValueError):
    """A configuration problem, described in one line that names the key or file."""


def _spec(default: Any, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
          hi_open: bool = False, doc: str = "", choices: tuple[str, ...] | None = None) -> Any:
    """A field with its allowed range (bounds apply to every element of a tuple)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc, "choices": choices}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples for sequence defaults")
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class PhysicsConfig:
    timestep: float = _spec(0.001, lo=1e-5, hi=0.005, doc="physics step h [s]; contact damping derives from it")
    integrator: str = _spec("implicitfast", choices=("implicitfast", "euler"),
                            doc="the one-step restitution recipe breaks with RK4 (reference/ball.md)")
    speculative: bool = _spec(False, doc="MuJoCo speculative contacts; off: measured, they wreck the racket's "
                              "restitution above 8 m/s (README, physics)")
    noslip_iterations: int = _spec(10, lo=0, hi=1000, doc="friction taken out of the main solve")
    impratio: float = _spec(1e-5, lo=0.0, lo_open=True, doc="global; tiny so that friction does not alter COR")
    air_density: float = _spec(1.2, lo=0.0, lo_open=True, doc="[kg/m^3], for drag and Magnus")
    gravity: float = _spec(9.81, lo=0.0, doc="[m/s^2]")
    contact_stiffness: float = _spec(200.0, lo=0.0, lo_open=True,
                                     doc="direct-form solref stiffness of the one-step ball contacts")


@dataclass(frozen=True)
class BallConfig:
    radius: float = _spec(0.02, lo=0.0, lo_open=True, hi=0.1, doc="[m], ITTF 40 mm ball")
    mass: float = _spec(0.0027, lo=0.0, lo_open=True, hi=0.1, doc="[kg]")
    drag_k: float = _spec(0.134, lo=0.0, doc="k of a_drag = -k |v| v [1/m]")
    magnus: float = _spec(0.0076, lo=0.0, doc="C_M of a_Magnus = C_M (w x v)")


@dataclass(frozen=True)
class TableConfig:
    height: float = _spec(0.76, lo=0.0, lo_open=True, doc="surface above the floor [m]")
    length: float = _spec(2.74, lo=0.0, lo_open=True, doc="along y [m]")
    width: float = _spec(1.525, lo=0.0, lo_open=True, doc="along x [m]")
    cor: float = _spec(0.88, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="normal restitution, ball on table")
    friction: float = _spec(0.2, lo=0.0, doc="Coulomb friction, ball on table")
    net_height: float = _spec(0.1525, lo=0.0, lo_open=True, doc="[m]")
    net_overhang: float = _spec(0.1525, lo=0.0, doc="net beyond each side line [m]")


@dataclass(frozen=True)
class RacketConfig:
    cor: float = _spec(0.78, lo=0.0, hi=1.0, lo_open=True, hi_open=True, doc="normal restitution, ball on racket")
    friction: float = _spec(0.0, lo=0.0,
                            doc="Coulomb friction, ball on racket; 0 is the frictionless mirror-law racket")
    radius: float = _spec(0.076, lo=0.03, hi=0.15, doc="blade radius [m]")
    thickness: float = _spec(0.024, lo=0.002, hi=0.05,
                             doc="collision thickness of the blade [m]; no tunnelling below (r + t/2)/h")
    blade_mass: float = _spec(0.12, lo=0.0, lo_open=True, hi=0.5, doc="[kg]")
    handle_mass: float = _spec(0.05, lo=0.0, hi=0.5, doc="[kg]")
    handle_length: float = _spec(0.10, lo=0.0, hi=0.3, doc="[m]")
    offset: float = _spec(0.30, lo=0.0, hi=0.6, doc="blade centre from the wrist centre along the last axis [m]")
    face_roll: float = _spec(-math.pi / 2, lo=-math.pi, hi=math.pi,
                             doc="blade rotation about the end-effector x axis [rad] (MPI: -90 deg)")


@dataclass(frozen=True)
class RobotConfig:
    model: str = _spec("wam", choices=("wam",), doc="arm model under models/")
    mount_pos: tuple[float, float, float] = _spec(
        (0.0, -2.52, 1.67), doc="world position of DH frame 0 (J1/J2 intersection) [m]")
    mount_rpy: tuple[float, float, float] = _spec(
        (math.pi, 0.0, 0.0), lo=-2 * math.pi, hi=2 * math.pi,
        doc="mount orientation, roll-pitch-yaw about fixed x, y, z [rad]; roll pi hangs the arm from the ceiling")
    rest_posture: tuple[float, ...] = _spec(
        (0.98, -0.88, -0.84, 1.74, -1.19, 0.11, 0.49),
        doc="joint posture held while waiting [rad]; the racket 0.37 m in front of the base, face to the table")
    kp: tuple[float, ...] = _spec((200.0, 300.0, 100.0, 100.0, 10.0, 10.0, 2.5), lo=0.0,
                                  doc="PD stiffness [N m/rad] (MPI SL defaults)")
    kd: tuple[float, ...] = _spec((7.0, 15.0, 5.0, 2.5, 0.3, 0.3, 0.05), lo=0.0, doc="PD damping [N m s/rad]")
    control_rate: float = _spec(500.0, lo=1.0, hi=10000.0, doc="joint control rate [Hz]")


@dataclass(frozen=True)
class LauncherConfig:
    """Ball gun at the far end (MPI): position ranges and initial velocity and spin ranges (uniform)."""

    position_min: tuple[float, float, float] = _spec((-0.15, 1.57, 0.89), doc="[m]")
    position_max: tuple[float, float, float] = _spec((0.15, 1.62, 0.93), doc="[m]")
    velocity_min: tuple[float, float, float] = _spec((-0.3, -5.5, 3.2), doc="[m/s]")
    velocity_max: tuple[float, float, float] = _spec((0.3, -5.0, 3.6), doc="[m/s]")
    spin_min: tuple[float, float, float] = _spec((0.0, -10.0, -10.0), doc="[rad/s]")
    spin_max: tuple[float, float, float] = _spec((40.0, 10.0, 10.0), doc="[rad/s]")


@dataclass(frozen=True)
class HangingConfig:
    anchor: tuple[float, float, float] = _spec((0.35, -1.95, 2.0), doc="ceiling point of the string [m]")
    string_length: float = _spec(0.95, lo=0.05, hi=2.0, doc="[m]")
    enabled: bool = _spec(False, doc="attach the string (the hanging scenario turns it on)")


@dataclass(frozen=True)
class TrialConfig:
    duration: float = _spec(3.0, lo=0.0, lo_open=True, hi=60.0, doc="simulated time of a trial [s]")


@dataclass(frozen=True)
class Config:
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    ball: BallConfig = field(default_factory=BallConfig)
    table: TableConfig = field(default_factory=TableConfig)
    racket: RacketConfig = field(default_factory=RacketConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    launcher: LauncherConfig = field(default_factory=LauncherConfig)
    hanging: HangingConfig = field(default_factory=HangingConfig)
    trial: TrialConfig = field(default_factory=TrialConfig)

    def replace(self, **sections: Any) -> Config:
        return dataclasses.replace(self, **sections)


# ----------------------------------------------------------------------------------------------- building

def _coerce(key: str, hint: Any, value: Any) -> Any:
    """Check `value` against the field's type and return it in canonical form (tuples, floats)."""
    origin = get_origin(hint)
    if origin is tuple:
        args = get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list of numbers, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            elem, n = args[0], None
        else:
            elem, n = args[0], len(args)
        if n is not None and len(value) != n:
            raise ConfigError(f"{key}: expected {n} numbers, got {len(value)}")
        return tuple(_coerce(f"{key}[{i}]", elem, v) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {hint} for {key}")


def _check_range(key: str, meta: dict, value: Any) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if isinstance(v, (bool, str)):
            continue
        lo, hi = meta.get("lo"), meta.get("hi")
        if lo is not None and (v < lo or (meta.get("lo_open") and v == lo)):
            raise ConfigError(f"{key}: {v!r} is out of range (must be {'>' if meta.get('lo_open') else '>='} {lo})")
        if hi is not None and (v > hi or (meta.get("hi_open") and v == hi)):
            raise ConfigError(f"{key}: {v!r} is out of range (must be {'<' if meta.get('hi_open') else '<='} {hi})")
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{key}: {value!r} is not one of {', '.join(choices)}")


def _build(cls: type, data: dict, prefix: str) -> Any:
    hints = get_type_hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            full = f"{prefix}{key}"
            raise ConfigError(f"unknown config key '{full}' (known in this section: {', '.join(names)})")
    kwargs = {}
    for name, f in names.items():
        full = f"{prefix}{name}"
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            sub = data.get(name, {})
            if not isinstance(sub, dict):
                raise ConfigError(f"{full}: expected a table of keys, got {sub!r}")
            kwargs[name] = _build(hint, sub, f"{full}.")
        elif name in data:
            value = _coerce(full, hint, data[name])
            _check_range(full, f.metadata, value)
            kwargs[name] = value
    return cls(**kwargs)


def _check_cross_fields(cfg: Config) -> None:
    n = len(cfg.robot.rest_posture)
    for key in ("kp", "kd"):
        if len(getattr(cfg.robot, key)) != n:
            raise ConfigError(f"robot.{key}: expected {n} values (one per joint of robot.rest_posture)")
    launcher = cfg.launcher
    for lo_key, hi_key in (("position_min", "position_max"), ("velocity_min", "velocity_max"),
                           ("spin_min", "spin_max")):
        lo, hi = getattr(launcher, lo_key), getattr(launcher, hi_key)
        if any(a > b for a, b in zip(lo, hi)):
            raise ConfigError(f"launcher.{lo_key}: must not exceed launcher.{hi_key} in any component")
    ratio = 1.0 / (cfg.robot.control_rate * cfg.physics.timestep)
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"robot.control_rate: {cfg.robot.control_rate:g} Hz is not a whole divisor of the "
                          f"physics rate {1.0 / cfg.physics.timestep:g} Hz")
    if cfg.hanging.anchor[2] - cfg.hanging.string_length <= cfg.ball.radius + 0.02:
        raise ConfigError("hanging.string_length: the hanging ball would be below the floor")


def from_dict(data: dict) -> Config:
    cfg = _build(Config, data, "")
    _check_cross_fields(cfg)
    return cfg


def to_dict(cfg: Any) -> dict:
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        out[f.name] = to_dict(value) if dataclasses.is_dataclass(value) else (
            list(value) if isinstance(value, tuple) else value)
    return out


def _parse_value(text: str) -> Any:
    """A --set value as TOML (numbers, booleans, lists, quoted strings); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key=value`` strings (dotted keys) to a nested dict, returning a new dict."""
    import copy

    data = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not all(parts):
            raise ConfigError(f"--set {item!r}: malformed key")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"unknown config key '{key}'")
        node[parts[-1]] = _parse_value(text.strip())
    return data


def load(path: str | Path | None = None, overrides: list[str] | None = None) -> Config:
    """The configuration from a TOML file (or the defaults) with ``key=value`` overrides applied."""
    data: dict = {}
    if path is not None:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise ConfigError(f"config file '{path}' does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"config file '{path}' cannot be read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file '{path}' is not valid TOML: {exc}") from None
    return from_dict(apply_overrides(data, overrides or []))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def to_toml(cfg: Config) -> str:
    """The resolved configuration as TOML; `load` of this text gives back an equal Config."""
    lines = []
    for section, values in to_dict(cfg).items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {_toml_value(v)}" for key, v in values.items()]
        lines.append("")
    return "\n".join(lines)


def describe() -> list[tuple[str, str, str]]:
    """(key, default, doc) of every key, for the README and `--help`."""
    rows = []
    for sec in dataclasses.fields(Config):
        cls = get_type_hints(Config)[sec.name]
        for f in dataclasses.fields(cls):
            default = f.default
            rows.append((f"{sec.name}.{f.name}", _toml_value(default), f.metadata.get("doc", "")))
    return rows
