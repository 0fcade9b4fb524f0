"""Load and validate a trunk configuration (YAML) into a `TrunkConfig`.

A configuration fixes everything about one physical (or simulated) trunk: its geometry, its
joint limits, the mouth, the servo map and the bus. Loading rejects unknown keys (typos) and
every error names the file and the key path::

    config/trunk.yaml: joints.limits[3].head_deg: min 40 > max 30

Files are for people, so angles are in degrees (keys end in ``_deg``); a `TrunkConfig` holds SI
units (metres, radians) only.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trunkbot.config_gripper import GripperConfig, parse_gripper
from trunkbot.errors import ConfigError
from trunkbot.files import builtin, builtin_names, data_path, load_yaml
from trunkbot.hardware.control_table import MODELS
from trunkbot.hardware.ticks import ticks_to_angle

ROLES = ("head", "pitch")

# Baud rates an X-series servo can be set to (Baud Rate register, e-manual).
SERVO_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)
SDK_BAUDS = SERVO_BAUDS[:-1]  # dynamixel-sdk's PortHandler has no 4.5 Mbps setting


def default_config_path() -> Path:
    """The thesis trunk shipped inside the package (works from any directory)."""
    return data_path("trunk.yaml")


@dataclass(frozen=True)
class ServoSpec:
    """One servo of the chain: which joint and axis it drives, and how its ticks map to angles.

    Ticks map to angles by ``trunkbot.hardware.ticks`` (direction, offset from the centre
    tick); the servo itself must stay within ``[min_ticks, max_ticks]`` (its own ticks,
    checked after the mapping).
    """

    joint: int
    role: str  # "head" or "pitch"
    id: int
    model: str
    direction: int = 1
    offset_ticks: int = 0
    min_ticks: int = 0
    max_ticks: int = 4095


@dataclass(frozen=True)
class BusConfig:
    port: str | None = None
    baud: int = 1_000_000
    protocol: float = 2.0
    return_delay_us: int = 0
    rate_hz: float = 100.0
    # Hardware layer (trunkbot.hardware.bus); register units are the e-manual's.
    watchdog_ms: int = 0  # Bus Watchdog (98), multiple of 20 ms; 0 = off
    profile_velocity: int = 0  # Profile Velocity (112), 0.229 rpm units; 0 = no profile
    profile_acceleration: int = 0  # Profile Acceleration (108), 214.577 rpm² units
    on_hardware_error: str = "stop"  # "stop", or "reboot" (reboot the servo and resync)
    on_close: str = "hold"  # "hold" (torque stays on) or "torque_off"
    retries: int = 2  # extra tries after a lost or corrupt status packet
    health_rate_hz: float = 5.0  # how often temperature, voltage, load and errors are read
    comm_timeout_ms: int = 250  # no present positions for this long stops the motion


@dataclass(frozen=True)
class MassConfig:
    """Masses for the static load check (trunkbot.behaviors.load).

    Segment i carries joint i's two servos (mass by model, from the load module's table) plus
    ``structure_kg_per_m`` of frame and skin per metre; ``segments_kg`` (N,) replaces that
    estimate when given. A motion is refused when a servo's gravity torque exceeds
    ``max_load_fraction`` of its model's stall torque.
    """

    structure_kg_per_m: float = 0.25
    segments_kg: tuple[float, ...] | None = None
    max_load_fraction: float = 0.8


@dataclass(frozen=True)
class MotionLimits:
    """Joint speed and acceleration limits for planned motions. None: from the servo model —
    ``velocity_fraction`` of its no-load speed, and the acceleration that reaches that speed
    from rest in ``ramp_s``."""

    velocity_dps: float | None = None
    acceleration_dps2: float | None = None
    velocity_fraction: float = 0.5
    ramp_s: float = 0.4
    # A stall: a servo further than tracking_error_deg from its goal for tracking_window_s
    # (a lag spike shorter than the window is not one) stops the motion.
    tracking_error_deg: float = 20.0
    tracking_window_s: float = 0.3


@dataclass(frozen=True)
class TrunkConfig:
    """A validated trunk. Arrays are read-only views; shapes and units are in the names.

    - ``lengths_m`` (N,): segment i runs from P_i to P_(i+1).
    - ``radii_m`` (N+1,): the flesh/collision sphere radius at P_i.
    - ``limits_rad`` (N, 2, 2): ``[joint, (head|pitch), (min|max)]``, the tighter of the
      joint's limits and its servo's min_ticks..max_ticks.
    - ``servos``: 2N entries, ordered joint by joint, head then pitch.
    """

    name: str
    source: str
    lengths_m: np.ndarray
    radii_m: np.ndarray
    base_position_m: np.ndarray
    base_tilt_rad: float
    mouth_m: np.ndarray
    limits_rad: np.ndarray
    servos: tuple[ServoSpec, ...]
    bus: BusConfig
    calibration: str | None = None  # the calibration file applied to ``servos``, if any
    mass: MassConfig = MassConfig()
    motion_limits: MotionLimits = MotionLimits()
    gripper: GripperConfig | None = None

    @property
    def n_joints(self) -> int:
        return int(self.lengths_m.shape[0])

    def servo(self, joint: int, role: str) -> ServoSpec:
        return self.servos[2 * joint + ROLES.index(role)]

    def fingerprint(self) -> str:
        """A short hash of what makes a motion valid for this trunk: geometry, base, servo map.

        Recordings carry it so that replay can refuse a file made for another trunk.
        """
        payload = {
            "lengths_mm": [round(float(v) * 1000, 3) for v in self.lengths_m],
            "base_mm": [round(float(v) * 1000, 3) for v in self.base_position_m],
            "tilt_mdeg": round(math.degrees(self.base_tilt_rad) * 1000),
            "servos": [
                [s.joint, s.role, s.id, s.model, s.direction, s.offset_ticks] for s in self.servos
            ],
        }
        blob = json.dumps(payload, sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


# ---------------------------------------------------------------------------------------------
# Validation helpers: each takes the value and its key path, and raises ConfigError naming both.


class _Checker:
    """Carries the file name so every message starts with it."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, message: str) -> ConfigError:
        where = f"{self.source}: {path}" if path else self.source
        return ConfigError(f"{where}: {message}")

    def mapping(self, value: Any, path: str, allowed: set[str], required: set[str] = frozenset()
                ) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(path, f"expected a mapping, got {_kind(value)}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise self.fail(_join(path, str(unknown[0])),
                            f"unknown key (allowed here: {', '.join(sorted(allowed))})")
        missing = sorted(required - set(value))
        if missing:
            raise self.fail(path, f"missing key '{missing[0]}'")
        return value

    def number(self, value: Any, path: str, *, positive: bool = False,
               lo: float | None = None, hi: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(path, f"expected a number, got {_kind(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(path, f"{value} is not a finite number")
        if positive and x <= 0:
            raise self.fail(path, f"must be > 0, got {value}")
        if lo is not None and x < lo:
            raise self.fail(path, f"must be >= {lo}, got {value}")
        if hi is not None and x > hi:
            raise self.fail(path, f"must be <= {hi}, got {value}")
        return x

    def integer(self, value: Any, path: str, lo: int | None = None, hi: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"expected a whole number, got {_kind(value)}")
        if lo is not None and value < lo:
            raise self.fail(path, f"must be >= {lo}, got {value}")
        if hi is not None and value > hi:
            raise self.fail(path, f"must be <= {hi}, got {value}")
        return int(value)

    def vector(self, value: Any, path: str, length: int) -> np.ndarray:
        if not isinstance(value, list) or len(value) != length:
            raise self.fail(path, f"expected a list of {length} numbers, got {_kind(value)}")
        return np.array([self.number(v, f"{path}[{k}]") for k, v in enumerate(value)])

    def range_deg(self, value: Any, path: str) -> tuple[float, float]:
        lo, hi = self.vector(value, path, 2)
        if lo > hi:
            raise self.fail(path, f"min {_fmt(lo)} > max {_fmt(hi)}")
        if lo < -180 or hi > 180:
            raise self.fail(path, "limits must lie within -180..180 degrees")
        return float(lo), float(hi)

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"expected a non-empty string, got {_kind(value)}")
        return value


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"[:60]


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _fmt(x: float) -> str:
    return f"{x:g}"


# ---------------------------------------------------------------------------------------------
# The schema, section by section.

# Every top-level key a trunk file may have; anything else is a typo and is rejected.
_TOP_KEYS = {"name", "geometry", "base", "mouth_m", "joints", "servo_defaults", "servos", "bus",
             "calibration", "mass", "motion_limits", "gripper"}


def _geometry(c: _Checker, raw: dict[str, Any], joints: dict[str, Any]
              ) -> tuple[np.ndarray, np.ndarray]:
    """Segment lengths (N,) and point radii (N+1,), from the thesis taper or explicit lists."""
    g = c.mapping(raw, "geometry",
                  {"root_radius_m", "taper", "length_per_radius", "segments", "tip_radius_m"})
    count = joints.get("count")
    if "segments" in g:
        for key in ("root_radius_m", "taper", "length_per_radius"):
            if key in g:
                raise c.fail(f"geometry.{key}", "give either segments or the taper, not both")
        segs = g["segments"]
        if not isinstance(segs, list) or not segs:
            raise c.fail("geometry.segments", "expected a non-empty list of segments")
        lengths, radii = [], []
        for k, s in enumerate(segs):
            p = f"geometry.segments[{k}]"
            s = c.mapping(s, p, {"length_m", "radius_m"}, {"length_m", "radius_m"})
            lengths.append(c.number(s["length_m"], f"{p}.length_m", positive=True))
            radii.append(c.number(s["radius_m"], f"{p}.radius_m", positive=True))
        if "tip_radius_m" not in g:
            raise c.fail("geometry", "missing key 'tip_radius_m' (the sphere at the tip)")
        radii.append(c.number(g["tip_radius_m"], "geometry.tip_radius_m", positive=True))
        if count is not None and count != len(lengths):
            raise c.fail("joints.count",
                         f"{count} joints but geometry.segments lists {len(lengths)}")
        return np.array(lengths), np.array(radii)

    if count is None:
        raise c.fail("joints", "missing key 'count' (needed with the thesis taper)")
    n = c.integer(count, "joints.count", lo=1, hi=100)
    w0 = c.number(g.get("root_radius_m"), "geometry.root_radius_m", positive=True)
    taper = c.number(g.get("taper", 5.0), "geometry.taper", lo=1.0)
    per_radius = c.number(g.get("length_per_radius", 0.5), "geometry.length_per_radius",
                          positive=True)
    if "tip_radius_m" in g:
        raise c.fail("geometry.tip_radius_m", "only with explicit segments (the taper sets it)")
    # THESIS.md (3.1) and (3.2): w_i = w0 (1/taper)^(i/N), l_i = w_i / 2.
    i = np.arange(n + 1)
    radii = w0 * (1.0 / taper) ** (i / n)
    return per_radius * radii[:-1], radii


def _limits(c: _Checker, joints: dict[str, Any], n: int) -> np.ndarray:
    default = c.mapping(joints.get("default_limits", {}), "joints.default_limits",
                        {"head_deg", "pitch_deg"})
    head = c.range_deg(default.get("head_deg", [-60, 60]), "joints.default_limits.head_deg")
    pitch = c.range_deg(default.get("pitch_deg", [-60, 60]), "joints.default_limits.pitch_deg")
    limits = np.tile(np.array([head, pitch], dtype=float), (n, 1, 1))
    overrides = joints.get("limits", [])
    if not isinstance(overrides, list):
        raise c.fail("joints.limits", "expected a list of {joint, head_deg, pitch_deg}")
    seen: set[int] = set()
    for k, entry in enumerate(overrides):
        p = f"joints.limits[{k}]"
        e = c.mapping(entry, p, {"joint", "head_deg", "pitch_deg"}, {"joint"})
        j = c.integer(e["joint"], f"{p}.joint", lo=0, hi=n - 1)
        if j in seen:
            raise c.fail(f"{p}.joint", f"joint {j} is listed twice")
        seen.add(j)
        for axis, key in enumerate(("head_deg", "pitch_deg")):
            if key in e:
                limits[j, axis] = c.range_deg(e[key], f"{p}.{key}")
    return np.radians(limits)


def servo_angle(servo: ServoSpec, ticks: float) -> float:
    """The joint angle (rad) at which ``servo`` reads ``ticks``."""
    return ticks_to_angle(servo.direction, servo.offset_ticks, ticks)


def tighter_with_servo_ranges(limits: np.ndarray, servos: tuple[ServoSpec, ...],
                              source: str) -> np.ndarray:
    """Joint limits (N, 2, 2) rad narrowed to each servo's own min_ticks..max_ticks (a
    calibrated range, a servo whose horn sits near 0/4095), so that what the planner, the
    solvers and replay's checks allow is what the servo can do. A joint limit that is already
    the tighter one is kept exactly."""
    out = np.array(limits, dtype=float)
    for k, s in enumerate(servos):
        axis = ROLES.index(s.role)
        ends = sorted((servo_angle(s, s.min_ticks), servo_angle(s, s.max_ticks)))
        lo, hi = out[s.joint, axis]
        out[s.joint, axis] = (max(lo, ends[0]), min(hi, ends[1]))
        if out[s.joint, axis, 0] > out[s.joint, axis, 1]:
            raise ConfigError(
                f"{source}: servos[{k}] (id {s.id}, joint {s.joint} {s.role}): the joint "
                f"limits {math.degrees(lo):.1f}..{math.degrees(hi):.1f}° lie outside the "
                f"servo's min_ticks..max_ticks {s.min_ticks}..{s.max_ticks} "
                f"({math.degrees(ends[0]):.1f}..{math.degrees(ends[1]):.1f}°): widen one of "
                f"them or fix offset_ticks")
    return out


def _known_models() -> set[str]:
    """Model names the control table knows."""
    return set(MODELS)


def _servo(c: _Checker, raw: Any, path: str, defaults: dict[str, Any], n: int,
           models: set[str] | None) -> ServoSpec:
    keys = {"joint", "role", "id", "model", "direction", "offset_ticks", "min_ticks", "max_ticks"}
    s = c.mapping(raw, path, keys, {"joint", "role", "id"})
    merged = {**defaults, **s}
    joint = c.integer(merged["joint"], f"{path}.joint", lo=0, hi=n - 1)
    role = c.string(merged["role"], f"{path}.role")
    if role not in ROLES:
        raise c.fail(f"{path}.role", f"'{role}' is not one of head, pitch")
    model = c.string(merged.get("model", "XL430-W250"), f"{path}.model")
    if models is not None and model not in models:
        known = ", ".join(sorted(models))
        raise c.fail(f"{path}.model", f"unknown model '{model}' (known: {known})")
    direction = c.integer(merged.get("direction", 1), f"{path}.direction")
    if direction not in (-1, 1):
        raise c.fail(f"{path}.direction", f"must be 1 or -1, got {direction}")
    lo = c.integer(merged.get("min_ticks", 0), f"{path}.min_ticks", lo=0, hi=4095)
    hi = c.integer(merged.get("max_ticks", 4095), f"{path}.max_ticks", lo=0, hi=4095)
    if lo >= hi:
        raise c.fail(path, f"min_ticks {lo} >= max_ticks {hi}")
    return ServoSpec(
        joint=joint, role=role, id=c.integer(merged["id"], f"{path}.id", lo=0, hi=252),
        model=model, direction=direction,
        offset_ticks=c.integer(merged.get("offset_ticks", 0), f"{path}.offset_ticks",
                               lo=-4095, hi=4095),
        min_ticks=lo, max_ticks=hi,
    )


def _servos(c: _Checker, raw: dict[str, Any], n: int) -> tuple[ServoSpec, ...]:
    """The servo map: listed, or the default ids (joint i: head 2i+1, pitch 2i+2)."""
    models = _known_models()
    defaults = c.mapping(raw.get("servo_defaults", {}), "servo_defaults",
                         {"model", "direction", "offset_ticks", "min_ticks", "max_ticks"})
    if "servos" in raw:
        listed = raw["servos"]
        if not isinstance(listed, list):
            raise c.fail("servos", f"expected a list of servos, got {_kind(listed)}")
        specs = [_servo(c, s, f"servos[{k}]", defaults, n, models) for k, s in enumerate(listed)]
    else:
        specs = [
            _servo(c, {"joint": j, "role": role, "id": 2 * j + 1 + r}, "servo_defaults",
                   defaults, n, models)
            for j in range(n) for r, role in enumerate(ROLES)
        ]
    by_slot: dict[tuple[int, str], int] = {}
    by_id: dict[int, int] = {}
    for k, s in enumerate(specs):
        if s.id in by_id:
            raise c.fail(f"servos[{k}].id", f"{s.id} is used twice (also servos[{by_id[s.id]}])")
        by_id[s.id] = k
        if (s.joint, s.role) in by_slot:
            raise c.fail(f"servos[{k}]", f"joint {s.joint} has two {s.role} servos "
                                         f"(also servos[{by_slot[(s.joint, s.role)]}])")
        by_slot[(s.joint, s.role)] = k
    for j in range(n):
        for role in ROLES:
            if (j, role) not in by_slot:
                raise c.fail("servos", f"joint {j} has no {role} servo: every joint needs two "
                                       f"(head and pitch)")
    _check_dual_axis(c, specs, by_slot)
    return tuple(sorted(specs, key=lambda s: (s.joint, ROLES.index(s.role))))


def _check_dual_axis(c: _Checker, specs: list[ServoSpec],
                     by_slot: dict[tuple[int, str], int]) -> None:
    """A dual-axis body (2XL430/2XC430) is one joint's head and pitch: both axes the same
    model, so that the two ids of one body drive one joint."""
    try:
        from trunkbot.hardware.control_table import MODELS
    except ImportError:
        return
    for k, s in enumerate(specs):
        spec = MODELS.get(s.model)
        if spec is None or spec.axes != 2:
            continue
        other = specs[by_slot[(s.joint, "pitch" if s.role == "head" else "head")]]
        if other.model != s.model:
            raise c.fail(f"servos[{k}].model",
                         f"{s.model} is a dual-axis servo (two ids in one body): joint "
                         f"{s.joint}'s head and pitch must both be {s.model} (the other is "
                         f"{other.model})")


def _bus(c: _Checker, raw: Any) -> BusConfig:
    b = c.mapping(raw, "bus", {"port", "baud", "protocol", "return_delay_us", "rate_hz",
                               "watchdog_ms", "profile_velocity", "profile_acceleration",
                               "on_hardware_error", "on_close", "retries", "health_rate_hz",
                               "comm_timeout_ms"})
    port = b.get("port")
    if port is not None:
        port = c.string(port, "bus.port")
    baud = c.integer(b.get("baud", 1_000_000), "bus.baud")
    if baud not in SERVO_BAUDS:
        raise c.fail("bus.baud", f"{baud} is not a Dynamixel X baud rate "
                                 f"({', '.join(str(x) for x in SERVO_BAUDS)})")
    if baud not in SDK_BAUDS:
        raise c.fail("bus.baud", f"{baud}: dynamixel-sdk cannot set this rate on a port; "
                                 f"choose 4000000 or lower")
    protocol = c.number(b.get("protocol", 2.0), "bus.protocol")
    if protocol != 2.0:
        raise c.fail("bus.protocol", "only Protocol 2.0 is supported (X-series)")
    delay = c.integer(b.get("return_delay_us", 0), "bus.return_delay_us", lo=0, hi=508)
    if delay % 2:
        raise c.fail("bus.return_delay_us",
                     f"{delay} is not a multiple of 2 µs (the register's unit)")
    rate = c.number(b.get("rate_hz", 100.0), "bus.rate_hz", positive=True, hi=2000)
    watchdog = c.integer(b.get("watchdog_ms", 0), "bus.watchdog_ms", lo=0, hi=2540)
    if watchdog % 20:
        raise c.fail("bus.watchdog_ms", f"{watchdog} is not a multiple of 20 ms (the unit)")
    choices = {"on_hardware_error": ("stop", "reboot"), "on_close": ("hold", "torque_off")}
    picked = {}
    for key, allowed in choices.items():
        picked[key] = c.string(b.get(key, allowed[0]), f"bus.{key}")
        if picked[key] not in allowed:
            raise c.fail(f"bus.{key}", f"'{picked[key]}' is not one of {', '.join(allowed)}")
    return BusConfig(
        port=port, baud=baud, protocol=protocol, return_delay_us=delay, rate_hz=rate,
        watchdog_ms=watchdog,
        profile_velocity=c.integer(b.get("profile_velocity", 0), "bus.profile_velocity",
                                   lo=0, hi=32767),
        profile_acceleration=c.integer(b.get("profile_acceleration", 0),
                                       "bus.profile_acceleration", lo=0, hi=32767),
        on_hardware_error=picked["on_hardware_error"], on_close=picked["on_close"],
        retries=c.integer(b.get("retries", 2), "bus.retries", lo=0, hi=10),
        health_rate_hz=c.number(b.get("health_rate_hz", 5.0), "bus.health_rate_hz",
                                positive=True, hi=rate),
        # at least two cycles: one lost reply (retried within the cycle) must not stop a run
        comm_timeout_ms=c.integer(b.get("comm_timeout_ms", 250), "bus.comm_timeout_ms",
                                  lo=max(1, math.ceil(2000 / rate)), hi=5000),
    )


def _mass(c: _Checker, raw: Any, n: int) -> MassConfig:
    m = c.mapping(raw, "mass", {"structure_kg_per_m", "segments_kg", "max_load_fraction"})
    segments = None
    if m.get("segments_kg") is not None:
        segments = tuple(float(v) for v in c.vector(m["segments_kg"], "mass.segments_kg", n))
        if min(segments) < 0:
            raise c.fail("mass.segments_kg", "masses must be >= 0 kg")
    return MassConfig(
        structure_kg_per_m=c.number(m.get("structure_kg_per_m", 0.25),
                                    "mass.structure_kg_per_m", lo=0.0),
        segments_kg=segments,
        max_load_fraction=c.number(m.get("max_load_fraction", 0.8), "mass.max_load_fraction",
                                   positive=True),
    )


def _motion_limits(c: _Checker, raw: Any) -> MotionLimits:
    m = c.mapping(raw, "motion_limits",
                  {"velocity_dps", "acceleration_dps2", "velocity_fraction", "ramp_s",
                   "tracking_error_deg", "tracking_window_s"})
    v = m.get("velocity_dps")
    a = m.get("acceleration_dps2")
    return MotionLimits(
        velocity_dps=None if v is None else c.number(v, "motion_limits.velocity_dps",
                                                     positive=True),
        acceleration_dps2=None if a is None else c.number(a, "motion_limits.acceleration_dps2",
                                                          positive=True),
        velocity_fraction=c.number(m.get("velocity_fraction", 0.5),
                                   "motion_limits.velocity_fraction", positive=True, hi=1.0),
        ramp_s=c.number(m.get("ramp_s", 0.4), "motion_limits.ramp_s", positive=True),
        tracking_error_deg=c.number(m.get("tracking_error_deg", 20.0),
                                    "motion_limits.tracking_error_deg", positive=True, hi=180),
        tracking_window_s=c.number(m.get("tracking_window_s", 0.3),
                                   "motion_limits.tracking_window_s", positive=True, hi=10),
    )


def parse_config(raw: Any, source: str, base_dir: Path | None = None) -> TrunkConfig:
    """Validate an already-parsed YAML document. ``source`` names it in error messages;
    a relative ``calibration`` path is taken from ``base_dir`` (the config's directory)."""
    c = _Checker(source)
    top = c.mapping(raw, "", _TOP_KEYS, {"geometry"})
    name = c.string(top.get("name", Path(source).stem), "name")
    joints = c.mapping(top.get("joints", {}), "joints", {"count", "default_limits", "limits"})
    lengths, radii = _geometry(c, top["geometry"], joints)
    n = lengths.shape[0]

    base = c.mapping(top.get("base", {}), "base", {"position_m", "tilt_deg"})
    base_position = c.vector(base.get("position_m", [0.0, 0.0, 0.0]), "base.position_m", 3)
    tilt = c.number(base.get("tilt_deg", 25.0), "base.tilt_deg", lo=-180, hi=180)

    mouth = c.vector(top.get("mouth_m", [-0.06, 0.0, -0.26]), "mouth_m", 3)
    limits = _limits(c, joints, n)
    servos = _servos(c, top, n)
    bus = _bus(c, top.get("bus", {}))
    calibration = None
    if top.get("calibration") is not None:
        from trunkbot.hardware.calibration import apply_calibration

        calib = Path(c.string(top["calibration"], "calibration"))
        if not calib.is_absolute():
            calib = (base_dir or Path.cwd()) / calib
        calibration = str(calib)
        servos = apply_calibration(calib, servos, source)

    limits = tighter_with_servo_ranges(limits, servos, source)
    for arr in (lengths, radii, base_position, mouth, limits):
        arr.setflags(write=False)
    return TrunkConfig(
        name=name, source=source, lengths_m=lengths, radii_m=radii,
        base_position_m=base_position, base_tilt_rad=math.radians(tilt), mouth_m=mouth,
        limits_rad=limits, servos=servos, bus=bus, calibration=calibration,
        mass=_mass(c, top.get("mass", {}), n),
        motion_limits=_motion_limits(c, top.get("motion_limits", {})),
        gripper=parse_gripper(c, top.get("gripper"), servos),
    )


def load_config(path: str | Path | None = None) -> TrunkConfig:
    """Read and validate a trunk YAML; ``None`` is the thesis trunk shipped with trunkbot, and a
    bare name (``prototype8``) that is not a file here is a built-in config."""
    if path is not None and not str(path):
        raise ConfigError("--config was given an empty path; give a trunk YAML file")
    p = default_config_path() if path is None else Path(path)
    source = str(path) if path is not None else "trunk.yaml (built-in)"
    if path is not None and not p.exists():
        shipped = builtin("", path)
        if shipped is None:
            raise ConfigError(f"{source}: no such file (check the path given to --config; "
                              f"built-in configs: {', '.join(builtin_names())})")
        p, source = shipped, f"{shipped.name} (built-in)"
    raw = load_yaml(p, "trunk configuration (YAML)", source)
    return parse_config(raw, source, base_dir=p.parent)
