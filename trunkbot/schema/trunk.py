"""The trunk configuration file (trunkbot/data/trunk.yaml): geometry, limits, mouth, servos, bus.

Angles are degrees (keys end in ``_deg``), lengths metres (``_m``), masses kilograms (``_kg``);
`trunkbot.config.parse_config` validates with `TrunkFile` and builds a `TrunkConfig` in SI units.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from trunkbot.schema._base import MAX_JOINTS, MAX_NAME, At, Name, Strict, pair, vector3

ROLES = ("head", "pitch")
# Baud rates an X-series servo can be set to (Baud Rate register, e-manual).
SERVO_BAUDS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000)
SDK_BAUDS = SERVO_BAUDS[:-1]  # dynamixel-sdk's PortHandler has no 4.5 Mbps setting
DEFAULT_MODEL = "XL430-W250"
MAX_TRUNK_M = 10.0  # no trunk is longer: a bigger number is a typo (and overflows the planner)
MAX_PLACE_M = 10.0  # base and mouth coordinates, metres from the world origin
# The mouth sits near the trunk's root; farther than the trunk's length plus this is a typo or
# a unit slip. (A test rig may put it just out of reach; a feed then refuses its scene.)
MOUTH_SLACK_M = 1.0

Range = pair(-180.0, 180.0, "[min, max] in degrees")


def known_models() -> dict[str, float]:
    """Model name -> no-load speed (deg/s), from the hardware control table."""
    from trunkbot.hardware.control_table import MODELS

    return {name: spec.no_load_speed_rpm * 6.0 for name, spec in MODELS.items()}


class Segment(Strict):
    length_m: float = Field(gt=0, le=2.0, description="segment length P_i -> P_(i+1)")
    radius_m: float = Field(gt=0, le=1.0, description="flesh sphere radius at P_i")


class Geometry(Strict):
    """Either the thesis taper (root_radius_m, taper, length_per_radius with joints.count) or
    explicit segments with tip_radius_m."""

    root_radius_m: float = Field(None, gt=0, le=1.0,
                                        description="w0: the flesh sphere at P0 (taper)")
    taper: float = Field(5.0, ge=1.0, le=100.0, description="root : tip radius (taper)")
    length_per_radius: float = Field(0.5, gt=0, le=10.0,
                                     description="l_i = length_per_radius * w_i (taper)")
    segments: list[Segment] = Field(None, min_length=1, max_length=MAX_JOINTS,
                                           description="explicit segments, root first")
    tip_radius_m: float = Field(None, gt=0, le=1.0,
                                       description="the sphere at the tip (with segments)")

    @model_validator(mode="after")
    def _one_kind(self) -> Geometry:
        if self.segments is not None:
            for key in ("root_radius_m", "taper", "length_per_radius"):
                if self.given(key):
                    raise At(key, "give either segments or the taper, not both")
            if self.tip_radius_m is None:
                raise At("", "missing key 'tip_radius_m' (the sphere at the tip)")
        else:
            if self.tip_radius_m is not None:
                raise At("tip_radius_m", "only with explicit segments (the taper sets it)")
            if self.root_radius_m is None:
                raise At("", "missing key 'root_radius_m' (or give segments)")
        return self


class Base(Strict):
    position_m: vector3(-MAX_PLACE_M, MAX_PLACE_M) = Field(  # type: ignore[valid-type]
        default_factory=lambda: [0.0, 0.0, 0.0], description="P0 in the world frame")
    tilt_deg: float = Field(25.0, ge=-180, le=180,
                            description="the straight trunk's angle from straight down, to +x")


def _ordered(r: list[float]) -> None:
    if r[0] > r[1]:
        raise At("", f"min {r[0]:g} > max {r[1]:g}")


class AxisLimits(Strict):
    head_deg: Range = Field(default_factory=lambda: [-60.0, 60.0],  # type: ignore[valid-type]
                            description="[min, max] of every head servo")
    pitch_deg: Range = Field(default_factory=lambda: [-60.0, 60.0],  # type: ignore[valid-type]
                             description="[min, max] of every pitch servo")

    @model_validator(mode="after")
    def _order(self) -> AxisLimits:
        for key in ("head_deg", "pitch_deg"):
            try:
                _ordered(getattr(self, key))
            except At as e:
                raise At(key, e.message) from None
        return self


class JointLimit(Strict):
    joint: int = Field(ge=0, lt=MAX_JOINTS, description="the joint these limits replace")
    head_deg: Range = Field(None, description="[min, max]")  # type: ignore[valid-type]
    pitch_deg: Range = Field(None, description="[min, max]")  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _order(self) -> JointLimit:
        for key in ("head_deg", "pitch_deg"):
            if getattr(self, key) is not None:
                try:
                    _ordered(getattr(self, key))
                except At as e:
                    raise At(key, e.message) from None
        return self


class Joints(Strict):
    count: int = Field(None, ge=1, le=MAX_JOINTS,
                              description="joint count N (needed with the taper)")
    default_limits: AxisLimits = Field(default_factory=AxisLimits)
    limits: list[JointLimit] = Field(default_factory=list, max_length=MAX_JOINTS,
                                     description="per-joint overrides")


class ServoDefaults(Strict):
    model: Name = Field(DEFAULT_MODEL, description="Dynamixel model (control table name)")
    direction: Literal[1, -1] = Field(1, description="1, or -1 for a mirrored horn")
    offset_ticks: int = Field(0, ge=-4095, le=4095, description="ticks at the straight pose - 2048")
    min_ticks: int = Field(0, ge=0, le=4095, description="the servo's own lower position limit")
    max_ticks: int = Field(4095, ge=0, le=4095, description="the servo's own upper limit")

    @model_validator(mode="after")
    def _model_known(self) -> ServoDefaults:
        _check_model(self.model)
        return self


def _check_model(name: str | None) -> None:
    models = known_models()
    if name is not None and name not in models:
        raise At("model", f"unknown model '{name}' (known: {', '.join(sorted(models))})")


# Position-loop gain keys -> the X-series RAM registers they set (e-manual, "Position PID Gain,
# Feedforward 1st/2nd Gains"; each 0..16383). Bring-up writes them at every start.
GAIN_REGISTERS = {
    "position_p": "Position P Gain", "position_i": "Position I Gain",
    "position_d": "Position D Gain", "feedforward_1st": "Feedforward 1st Gain",
    "feedforward_2nd": "Feedforward 2nd Gain",
}


def _gain(what: str) -> object:
    return Field(None, ge=0, le=16383, description=f"{what} (0..16383); default: the firmware's")


class Gains(Strict):
    """Gains for one servo class or one servo: the keys set are written, the others are left
    at the servo's own value (the factory default after power-up)."""

    position_p: int | None = _gain("Position P Gain (84), KPP = value/128")
    position_i: int | None = _gain("Position I Gain (82), KPI = value/65536")
    position_d: int | None = _gain("Position D Gain (80), KPD = value/16")
    feedforward_1st: int | None = _gain("Feedforward 1st Gain (90), velocity, K = value/4")
    feedforward_2nd: int | None = _gain("Feedforward 2nd Gain (88), acceleration, K = value/4")

    def registers(self) -> dict[str, int]:
        """register name -> value, for the keys that are set."""
        return {GAIN_REGISTERS[k]: v for k, v in self.model_dump().items() if v is not None}


class Servo(Strict):
    joint: int = Field(ge=0, lt=MAX_JOINTS, description="joint index (0 = root)")
    role: Literal["head", "pitch"] = Field(description="which axis it drives")
    id: int = Field(ge=0, le=252, description="Dynamixel id")
    model: Name = Field(None, description="default: servo_defaults.model")
    direction: Literal[1, -1] = Field(None, description="default: servo_defaults")
    offset_ticks: int = Field(None, ge=-4095, le=4095, description="default: "
                                     "servo_defaults")
    min_ticks: int = Field(None, ge=0, le=4095, description="default: servo_defaults")
    max_ticks: int = Field(None, ge=0, le=4095, description="default: servo_defaults")
    gains: Gains | None = Field(None, description="this servo's own position-loop gains; "
                                "they win over the model's in `gains`")

    @model_validator(mode="after")
    def _model_known(self) -> Servo:
        _check_model(self.model)
        return self


class Bus(Strict):
    port: Name | None = Field(None, description="serial port, e.g. /dev/ttyUSB0 (--port wins)")
    baud: int = Field(1_000_000, description=f"one of {', '.join(map(str, SDK_BAUDS))}")
    protocol: float = Field(2.0, description="Dynamixel protocol: 2.0 only")
    return_delay_us: int = Field(0, ge=0, le=508, description="Return Delay Time, multiple of 2")
    rate_hz: float = Field(100.0, gt=0, le=2000, description="control loop rate")
    watchdog_ms: int = Field(0, ge=0, le=2540,
                             description="Bus Watchdog, multiple of 20; 0 = off")
    profile_velocity: int = Field(0, ge=0, le=32767,
                                  description="Profile Velocity (112), 0.229 rpm units; 0 = none")
    profile_acceleration: int = Field(0, ge=0, le=32767, description="Profile Acceleration "
                                      "(108), 214.577 rpm² units; 0 = none")
    on_hardware_error: Literal["stop", "reboot"] = Field(
        "stop", description="stop, or reboot the servo and resync")
    on_close: Literal["hold", "torque_off"] = Field("hold", description="torque at the end")
    retries: int = Field(2, ge=0, le=10, description="extra tries after a lost status packet")
    health_rate_hz: float = Field(5.0, gt=0, le=2000,
                                  description="temperature/voltage/load reads, <= rate_hz")
    comm_timeout_ms: int = Field(250, ge=1, le=5000, description="no positions this long stops "
                                 "the motion; at least two cycles")

    @model_validator(mode="after")
    def _consistent(self) -> Bus:
        shown = ", ".join(str(x) for x in SERVO_BAUDS)
        if self.baud not in SERVO_BAUDS:
            raise At("baud", f"{self.baud} is not a Dynamixel X baud rate ({shown})")
        if self.baud not in SDK_BAUDS:
            raise At("baud", f"{self.baud}: dynamixel-sdk cannot set this rate on a port; "
                             f"choose 4000000 or lower")
        if self.protocol != 2.0:
            raise At("protocol", "only Protocol 2.0 is supported (X-series)")
        if self.return_delay_us % 2:
            raise At("return_delay_us",
                     f"{self.return_delay_us} is not a multiple of 2 µs (the register's unit)")
        if self.watchdog_ms % 20:
            raise At("watchdog_ms", f"{self.watchdog_ms} is not a multiple of 20 ms (the unit)")
        if self.health_rate_hz > self.rate_hz:
            raise At("health_rate_hz", f"must be <= {self.rate_hz:g} (rate_hz), got "
                                       f"{self.health_rate_hz:g}")
        # at least two cycles: one lost reply (retried within the cycle) must not stop a run
        least = max(1, math.ceil(2000 / self.rate_hz))
        if self.comm_timeout_ms < least:
            raise At("comm_timeout_ms", f"must be >= {least} (two cycles at {self.rate_hz:g} "
                                        f"Hz), got {self.comm_timeout_ms}")
        return self


class Mass(Strict):
    structure_kg_per_m: float = Field(0.25, ge=0, le=20,
                                      description="frame and skin per metre of trunk")
    segments_kg: list[Annotated[float, Field(ge=0, le=20)]] | None = Field(
        None, min_length=1, max_length=MAX_JOINTS, description="N masses, replaces the "
        "estimate")
    max_load_fraction: float = Field(0.8, gt=0, le=1.0,
                                     description="refuse above this fraction of stall torque")


class MotionLimitsFile(Strict):
    velocity_dps: float | None = Field(None, gt=0, le=3600, description="joint speed limit; "
                                       "default velocity_fraction of the servo's no-load speed")
    acceleration_dps2: float | None = Field(None, gt=0, le=100_000, description="joint "
                                            "acceleration limit; default from ramp_s")
    velocity_fraction: float = Field(0.5, gt=0, le=1.0,
                                     description="of the no-load speed, when velocity_dps unset")
    ramp_s: float = Field(0.4, gt=0, le=10, description="rest to full speed, when "
                          "acceleration_dps2 unset")
    tracking_error_deg: float = Field(20.0, gt=0, le=180,
                                      description="a servo this far from its goal ...")
    tracking_window_s: float = Field(0.3, gt=0, le=10, description="... for this long stalls")


class Planning(Strict):
    clearance_m: float = Field(0.010, ge=0, le=0.1, description="the flesh keeps this far from "
                               "the table, the other items, the head and itself")
    mouth_tolerance_m: float = Field(0.04, gt=0, le=0.5, description="the food's centre this "
                                     "near the mouth, or the plan is refused "
                                     "(mouth_unreachable)")


class HeadSphereFile(Strict):
    center_m: vector3(-MAX_PLACE_M, MAX_PLACE_M) = Field(  # type: ignore[valid-type]
        description="centre, world frame")
    radius_m: float = Field(gt=0, le=5.0, description="radius")


class Head(Strict):
    spheres: list[HeadSphereFile] = Field(max_length=32, description="the elephant's head and "
                                          "body around the mouth, as obstacles")


class Gripper(Strict):
    id: int = Field(ge=0, le=252, description="Dynamixel id; not one of the joints' servos")
    model: Name = Field("XL330-M288", description="a model with current control (Goal Current)")
    open_deg: float = Field(ge=-180, le=180, description="servo angle with the fingers open")
    closed_deg: float = Field(ge=-180, le=180, description="servo angle with the fingers "
                              "touching")
    goal_current_ma: float = Field(gt=0, description="grip force: the servo stops pushing at "
                                   "this current; at most the model's Current Limit")
    opening_m: float = Field(0.06, gt=0, le=0.5, description="finger gap when open")
    mass_kg: float = Field(0.03, ge=0, le=5.0, description="servo and fingers, at the tip")
    settle_s: float = Field(2.0, gt=0, le=30, description="longest wait for the fingers to stop")

    @model_validator(mode="after")
    def _servo(self) -> Gripper:
        from trunkbot.hardware.control_table import model as servo_model

        try:
            spec = servo_model(self.model)
        except KeyError as exc:
            raise At("model", str(exc).strip("'\"")) from None
        if not spec.has("Goal Current"):
            raise At("model", f"{self.model} has no current control (Goal Current); use a "
                              f"model with current-based position mode, e.g. XL330-M288")
        if self.open_deg == self.closed_deg:
            raise At("", "open_deg and closed_deg are the same angle")
        limit_ma = round(spec.register("Current Limit").default * (spec.current_unit_ma or 1.0),
                         1)
        if self.goal_current_ma > limit_ma:
            raise At("goal_current_ma", f"must be <= {limit_ma:g} ({spec.name}'s Current "
                                        f"Limit), got {self.goal_current_ma:g}")
        # the canonical name ("XL330-M288-T" is the XL330-M288)
        object.__setattr__(self, "model", spec.name)
        return self


class TrunkFile(Strict):
    name: Name = Field(None, description="default: the file name")
    geometry: Geometry
    base: Base = Field(default_factory=Base)
    mouth_m: vector3(-MAX_PLACE_M, MAX_PLACE_M) = Field(  # type: ignore[valid-type]
        default_factory=lambda: [-0.06, 0.0, -0.26],
        description="where the food must end up, world frame; at most the trunk's length "
                    "+ 1 m from the base")
    joints: Joints = Field(default_factory=Joints)
    servo_defaults: ServoDefaults = Field(default_factory=ServoDefaults)
    servos: list[Servo] = Field(None, max_length=2 * MAX_JOINTS, description="default: "
                                       "joint i head id 2i+1, pitch id 2i+2")
    bus: Bus = Field(default_factory=Bus)
    gains: dict[Name, Gains] = Field(default_factory=dict, max_length=64, description="position"
                                     "-loop gains by servo model, written at every bring-up")
    calibration: str | None = Field(None, min_length=1, max_length=4096, description="a "
                                    "calibration file, relative to this file's folder")
    mass: Mass = Field(default_factory=Mass)
    motion_limits: MotionLimitsFile = Field(default_factory=MotionLimitsFile)
    planning: Planning = Field(default_factory=Planning)
    head: Head | None = Field(None, description="default: no head obstacles")
    gripper: Gripper | None = Field(None, description="a gripper servo at the tip; default none")

    @property
    def n_joints(self) -> int:
        g = self.geometry
        return len(g.segments) if g.segments is not None else int(self.joints.count or 0)

    @model_validator(mode="after")
    def _whole(self) -> TrunkFile:
        g, n = self.geometry, self.n_joints
        if g.segments is not None:
            if self.joints.count is not None and self.joints.count != n:
                raise At("joints.count", f"{self.joints.count} joints but geometry.segments "
                                         f"lists {n}")
        elif self.joints.count is None:
            raise At("joints", "missing key 'count' (needed with the thesis taper)")
        length = self.trunk_length_m()
        if length > MAX_TRUNK_M:
            raise At("geometry", f"the trunk would be {length:.3g} m long; no trunk is longer "
                                 f"than {MAX_TRUNK_M:g} m (lengths are metres)")
        away = math.dist(self.mouth_m, self.base.position_m)
        if away > length + MOUTH_SLACK_M:
            raise At("mouth_m", f"{away:.3g} m from the base, but the trunk is {length:.3g} m "
                                f"long: the mouth is at most {MOUTH_SLACK_M:g} m beyond its "
                                f"reach (metres, world frame)")
        seen: set[int] = set()
        for k, lim in enumerate(self.joints.limits):
            if lim.joint >= n:
                raise At(f"joints.limits[{k}].joint", f"must be <= {n - 1} ({n} joints), got "
                                                      f"{lim.joint}")
            if lim.joint in seen:
                raise At(f"joints.limits[{k}].joint", f"joint {lim.joint} is listed twice")
            seen.add(lim.joint)
        if self.mass.segments_kg is not None and len(self.mass.segments_kg) != n:
            raise At("mass.segments_kg", f"expected {n} masses (one per segment), got "
                                         f"{len(self.mass.segments_kg)}")
        self._check_servos(n)
        self._check_speed()
        self._check_gains()
        if self.gripper is not None:
            for s in self.servos or ():
                if s.id == self.gripper.id:
                    raise At("gripper.id", f"{s.id} is also joint {s.joint}'s {s.role} servo: "
                                           f"give the gripper an id of its own")
            if self.servos is None and 1 <= self.gripper.id <= 2 * n:
                raise At("gripper.id", f"{self.gripper.id} is one of the default servo ids "
                                       f"1..{2 * n}: give the gripper an id of its own")
        return self

    def trunk_length_m(self) -> float:
        g = self.geometry
        if g.segments is not None:
            return float(sum(s.length_m for s in g.segments))
        n, w0 = int(self.joints.count or 1), float(g.root_radius_m or 0.0)
        return float(sum(g.length_per_radius * w0 * (1.0 / g.taper) ** (i / n)
                         for i in range(n)))

    def _check_servos(self, n: int) -> None:
        d = self.servo_defaults
        if self.servos is None:
            if d.min_ticks >= d.max_ticks:
                raise At("servo_defaults", f"min_ticks {d.min_ticks} >= max_ticks "
                                           f"{d.max_ticks}")
            return
        by_id: dict[int, int] = {}
        by_slot: dict[tuple[int, str], int] = {}
        for k, s in enumerate(self.servos):
            p = f"servos[{k}]"
            if s.joint >= n:
                raise At(f"{p}.joint", f"must be <= {n - 1} ({n} joints), got {s.joint}")
            lo = d.min_ticks if s.min_ticks is None else s.min_ticks
            hi = d.max_ticks if s.max_ticks is None else s.max_ticks
            if lo >= hi:
                raise At(p, f"min_ticks {lo} >= max_ticks {hi}")
            if s.id in by_id:
                raise At(f"{p}.id", f"{s.id} is used twice (also servos[{by_id[s.id]}])")
            by_id[s.id] = k
            if (s.joint, s.role) in by_slot:
                raise At(p, f"joint {s.joint} has two {s.role} servos (also "
                            f"servos[{by_slot[(s.joint, s.role)]}])")
            by_slot[(s.joint, s.role)] = k
        for j in range(n):
            for role in ROLES:
                if (j, role) not in by_slot:
                    raise At("servos", f"joint {j} has no {role} servo: every joint needs two "
                                       f"(head and pitch)")
        self._check_dual_axis(by_slot)

    def _check_dual_axis(self, by_slot: dict[tuple[int, str], int]) -> None:
        """A dual-axis body (2XL430/2XC430) is one joint's head and pitch: both axes the same
        model, so that the two ids of one body drive one joint."""
        from trunkbot.hardware.control_table import MODELS

        assert self.servos is not None
        default = self.servo_defaults.model
        for k, s in enumerate(self.servos):
            model = s.model or default
            if getattr(MODELS.get(model), "axes", 1) != 2:
                continue
            other = self.servos[by_slot[(s.joint, "pitch" if s.role == "head" else "head")]]
            if (other.model or default) != model:
                raise At(f"servos[{k}].model", f"{model} is a dual-axis servo (two ids in one "
                                               f"body): joint {s.joint}'s head and pitch must "
                                               f"both be {model} (the other is "
                                               f"{other.model or default})")

    def _check_gains(self) -> None:
        for name in self.gains:
            try:
                _check_model(name)
            except At as exc:
                raise At(f"gains.{name}", exc.message) from None

    def _check_speed(self) -> None:
        v = self.motion_limits.velocity_dps
        if v is None:
            return
        speeds = known_models()
        used = {s.model or self.servo_defaults.model for s in self.servos or ()} or {
            self.servo_defaults.model}
        fastest = max(speeds.get(m, 0.0) for m in used)
        if fastest and v > fastest:
            raise At("motion_limits.velocity_dps", f"{v:g} deg/s is faster than any servo of "
                     f"this trunk turns (the fastest, unloaded: {fastest:.0f} deg/s)")


__all__ = ["MAX_NAME", "ROLES", "SDK_BAUDS", "SERVO_BAUDS", "TrunkFile"]
