"""Load and validate a trunk configuration (YAML) into a `TrunkConfig`.

A configuration fixes everything about one physical (or simulated) trunk: its geometry, its
joint limits, the mouth, the servo map and the bus. Loading rejects unknown keys (typos) and
every error names the file and the key path::

    config/trunk.yaml: joints.limits[3].head_deg: min 40 > max 30

Files are for people, so angles are in degrees (keys end in ``_deg``); a `TrunkConfig` holds SI
units (metres, radians) only.

The file is checked by the schema (`trunkbot.schema.trunk.TrunkFile`: types, ranges, unknown
keys, duplicates, cross-checks); `parse_config` then only converts. To add a key: a field (type,
range, default, description) in the schema, its conversion in `parse_config`, then
``python -m trunkbot.schema.docs`` to regenerate docs/files.md.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trunkbot.errors import ConfigError
from trunkbot.files import builtin, builtin_names, data_path, load_yaml
from trunkbot.hardware.ticks import ticks_to_angle
from trunkbot.schema import trunk as schema
from trunkbot.schema._base import validate
from trunkbot.schema.trunk import ROLES, SDK_BAUDS, SERVO_BAUDS

__all__ = ["ROLES", "SDK_BAUDS", "SERVO_BAUDS", "TrunkConfig", "load_config", "parse_config"]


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
    # (register, value) of the position-loop gains bring-up writes (RAM, every start): the
    # config's `gains` for this model, overridden by the servo's own; () leaves the firmware's gains
    gains: tuple[tuple[str, int], ...] = ()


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
class PlanningConfig:
    """The motion planner's settings (trunkbot.planning, docs/planning.md).

    ``clearance_m``: the flesh keeps at least this far from the table, the other scene items,
    the head and itself at every control-rate sample (a real trunk is off its plan by backlash,
    encoder resolution and sag); only the grasp's own contact with its food is exempt.
    ``mouth_tolerance_m``: a plan whose food ends farther than this from the mouth is refused
    (``mouth_unreachable``): how near counts as in the mouth depends on the elephant's mouth.
    """

    clearance_m: float = 0.010
    mouth_tolerance_m: float = 0.04


@dataclass(frozen=True)
class HeadSphere:
    """One sphere of the elephant's head/body around the mouth, world frame (m)."""

    center_m: np.ndarray  # (3,)
    radius_m: float


@dataclass(frozen=True)
class GripperConfig:
    """A gripper servo at the tip (P_N), run in current-based position mode (Operating Mode 5).

    ``open_deg``/``closed_deg`` are the servo's angles (0 at tick 2048) with the fingers open
    (``opening_m`` apart) and touching; the gap is taken as linear in the angle between them.
    ``goal_current_ma`` (Goal Current) sets the grip force: the servo stops pushing at it.
    ``mass_kg`` (servo and fingers) is carried at the tip by the load model.
    """

    id: int
    model: str
    open_deg: float
    closed_deg: float
    goal_current_ma: float
    opening_m: float = 0.06
    mass_kg: float = 0.03
    settle_s: float = 2.0  # longest wait for the fingers to stop at a close or an open

    @property
    def open_rad(self) -> float:
        return math.radians(self.open_deg)

    @property
    def closed_rad(self) -> float:
        return math.radians(self.closed_deg)

    def angle_for_width_rad(self, width_m: float) -> float:
        """The angle (rad) at which the fingers are ``width_m`` apart."""
        frac = min(1.0, max(0.0, width_m / self.opening_m))
        return self.closed_rad + frac * (self.open_rad - self.closed_rad)

    def width_at_rad(self, angle_rad: float) -> float:
        """The finger gap (m) at servo angle ``angle_rad``."""
        span = self.open_rad - self.closed_rad
        frac = (angle_rad - self.closed_rad) / span if span else 0.0
        return self.opening_m * min(1.0, max(0.0, frac))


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
    planning: PlanningConfig = PlanningConfig()
    head: tuple[HeadSphere, ...] = ()  # the head/body as obstacles; () when the file has none
    gripper: GripperConfig | None = None

    @property
    def n_joints(self) -> int:
        return int(self.lengths_m.shape[0])

    def servo(self, joint: int, role: str) -> ServoSpec:
        return self.servos[2 * joint + ROLES.index(role)]

    @property
    def bus_ids(self) -> tuple[int, ...]:
        """Every servo id on the bus: the trunk's, then the tip gripper's if there is one."""
        extra = (self.gripper.id,) if self.gripper is not None else ()
        return tuple(s.id for s in self.servos) + extra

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


# ---------------------------------------------------------------------------------------------
# From the validated file (trunkbot.schema.trunk) to a TrunkConfig.


def _geometry(g: schema.Geometry, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Segment lengths (N,) and point radii (N+1,), from the thesis taper or explicit lists."""
    if g.segments is not None:
        return (np.array([s.length_m for s in g.segments], dtype=float),
                np.array([*(s.radius_m for s in g.segments), g.tip_radius_m], dtype=float))
    # THESIS.md (3.1) and (3.2): w_i = w0 (1/taper)^(i/N), l_i = w_i / 2.
    i = np.arange(n + 1)
    radii = float(g.root_radius_m) * (1.0 / g.taper) ** (i / n)
    return g.length_per_radius * radii[:-1], radii


def _limits(j: schema.Joints, n: int) -> np.ndarray:
    d = j.default_limits
    limits = np.tile(np.array([d.head_deg, d.pitch_deg], dtype=float), (n, 1, 1))
    for e in j.limits:
        for axis, value in enumerate((e.head_deg, e.pitch_deg)):
            if value is not None:
                limits[e.joint, axis] = value
    return np.radians(limits)


def _servos(f: schema.TrunkFile, n: int) -> tuple[ServoSpec, ...]:
    """The servo map: listed, or the default ids (joint i: head 2i+1, pitch 2i+2)."""
    d = f.servo_defaults
    listed = f.servos if f.servos is not None else [
        schema.Servo(joint=j, role=role, id=2 * j + 1 + r)
        for j in range(n) for r, role in enumerate(ROLES)]

    def pick(value: Any, default: Any) -> Any:
        return default if value is None else value

    specs = [ServoSpec(joint=s.joint, role=s.role, id=s.id, model=pick(s.model, d.model),
                       direction=pick(s.direction, d.direction),
                       offset_ticks=pick(s.offset_ticks, d.offset_ticks),
                       min_ticks=pick(s.min_ticks, d.min_ticks),
                       max_ticks=pick(s.max_ticks, d.max_ticks),
                       gains=_gains(f, s, pick(s.model, d.model))) for s in listed]
    return tuple(sorted(specs, key=lambda s: (s.joint, ROLES.index(s.role))))


def _gains(f: schema.TrunkFile, s: schema.Servo, model: str) -> tuple[tuple[str, int], ...]:
    """The gain registers of servo ``s``: its model's `gains`, then its own on top."""
    values = f.gains[model].registers() if model in f.gains else {}
    if s.gains is not None:
        values.update(s.gains.registers())
    return tuple(sorted(values.items()))


def parse_config(raw: Any, source: str, base_dir: Path | None = None) -> TrunkConfig:
    """Validate an already-parsed YAML document. ``source`` names it in error messages;
    a relative ``calibration`` path is taken from ``base_dir`` (the config's directory)."""
    f: schema.TrunkFile = validate(schema.TrunkFile, raw, source, "trunk configuration")
    n = f.n_joints
    lengths, radii = _geometry(f.geometry, n)
    base_position = np.array(f.base.position_m, dtype=float)
    mouth = np.array(f.mouth_m, dtype=float)
    limits = _limits(f.joints, n)
    servos = _servos(f, n)
    calibration = None
    gripper = None if f.gripper is None else GripperConfig(**f.gripper.model_dump())
    if f.calibration is not None:
        from trunkbot.hardware.calibration import apply_calibration, read_gripper_calibration

        calib = Path(f.calibration)
        if not calib.is_absolute():
            calib = (base_dir or Path.cwd()) / calib
        calibration = str(calib)
        servos = apply_calibration(calib, servos, source)
        taught = read_gripper_calibration(calib)
        if taught is not None:
            if gripper is None or taught.id != gripper.id:
                raise ConfigError(f"{calib}: gripper.id: servo {taught.id} is not the gripper "
                                  f"of {source}: calibrate again with this config")
            gripper = dataclasses.replace(gripper, open_deg=taught.open_deg,
                                          closed_deg=taught.closed_deg)

    limits = tighter_with_servo_ranges(limits, servos, source)
    for arr in (lengths, radii, base_position, mouth, limits):
        arr.setflags(write=False)
    b, m, ml = f.bus, f.mass, f.motion_limits
    return TrunkConfig(
        name=f.name if f.name is not None else Path(source).stem, source=source,
        lengths_m=lengths, radii_m=radii, base_position_m=base_position,
        base_tilt_rad=math.radians(f.base.tilt_deg), mouth_m=mouth, limits_rad=limits,
        servos=servos, calibration=calibration,
        bus=BusConfig(**b.model_dump()),
        mass=MassConfig(structure_kg_per_m=m.structure_kg_per_m,
                        segments_kg=None if m.segments_kg is None else tuple(m.segments_kg),
                        max_load_fraction=m.max_load_fraction),
        motion_limits=MotionLimits(**ml.model_dump()),
        planning=PlanningConfig(clearance_m=f.planning.clearance_m,
                                mouth_tolerance_m=f.planning.mouth_tolerance_m),
        head=_head(f.head),
        gripper=gripper,
    )


def _head(head: schema.Head | None) -> tuple[HeadSphere, ...]:
    if head is None:
        return ()
    spheres = []
    for sph in head.spheres:
        centre = np.array(sph.center_m, dtype=float)
        centre.setflags(write=False)
        spheres.append(HeadSphere(centre, sph.radius_m))
    return tuple(spheres)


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
