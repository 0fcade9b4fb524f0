"""Servo sizing: the lightest servo for each joint and axis that holds the feeding workspace.

The static load model is `trunkbot.behaviors.load`'s: segment i carries joint i's two servos and
``mass.structure_kg_per_m`` of frame and skin, lumped at its middle, and the food held is a
point mass at its centre. The torque on joint i's servos depends only on what lies beyond P_i,
so the choice runs from the tip to the root: at joint i every servo beyond is already chosen,
and the torque is linear in the mass the candidate pair adds to segment i,

    τ_i = a · (M_beyond + (c_i − P_i) × (m_i g))      (g = (0, 0, −9.81) m/s²)

A pair holds when both servos stay at or below ``mass.max_load_fraction`` of their stall torque
in every sample of the workspace (`trunkbot.behaviors.workspace`). Candidates are every pair of
single-axis catalogue models (head, pitch), and every dual-axis model as both axes; the
lightest pair that holds wins (ties: the larger margin). By default both servos of a joint
run on one supply (their input-voltage ranges overlap): a joint's two servos share one cable
and one supply run along the trunk, and a joint that mixes a 5 V X330 with a 12 V X430/X540
would need both supplies brought to it (``one_supply_per_joint=False`` allows that). Among the
pairs that hold, those whose bodies fit the segment (`trunkbot.behaviors.fit`: the bone long
enough for the pair's e-manual sizes, the flesh wide enough) come first; where none fits, the
one that needs the least extra bone length. Figures
(mass, stall torque at the rated voltage, currents, input voltage) are the shared servo data's,
from the e-manual.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from trunkbot.behaviors.fit import TOO_WIDE, joint_fit
from trunkbot.behaviors.load import G, segment_masses
from trunkbot.behaviors.load import tip_mass_kg as tip_mass
from trunkbot.behaviors.workspace import Workspace
from trunkbot.config import ROLES, TrunkConfig
from trunkbot.errors import ConfigError, PlanError
from trunkbot.hardware.control_table import MODELS, ModelSpec
from trunkbot.model import TrunkModel


def default_catalogue() -> list[str]:
    """Every X-series model in the servo data."""
    return [name for name, spec in MODELS.items() if spec.family.startswith("X")]


@dataclass(frozen=True)
class AxisChoice:
    joint: int
    role: str
    model: str
    mass_kg: float  # what this servo adds (half a dual-axis body)
    worst_load_fraction: float
    torque_nm: float  # the worst gravity torque it holds
    sample: int  # the workspace sample that sets it (-1: no samples)


@dataclass(frozen=True)
class Supply:
    """One power supply: the models it feeds, its voltage, the current it must give."""

    voltage_v: float
    models: tuple[str, ...]
    servo_count: int
    peak_current_a: float  # every servo at its own worst static load at once, plus standby
    stall_current_a: float  # every servo stalled at once (what its fuse must survive)


@dataclass(frozen=True)
class Sizing:
    axes: tuple[AxisChoice, ...]  # 2N, joint by joint, head then pitch
    segment_mass_kg: np.ndarray  # (N,) with the chosen servos
    supplies: tuple[Supply, ...]
    max_load_fraction: float
    tip_mass_kg: float = 0.0  # the gripper
    beyond: tuple[Beyond, ...] = ()  # grid placements no catalogue servo holds (not sized for)

    @property
    def total_mass_kg(self) -> float:
        return float(np.sum(self.segment_mass_kg)) + self.tip_mass_kg


def share_supply(a: ModelSpec, b: ModelSpec) -> bool:
    """Whether one supply can feed both models (their input-voltage ranges overlap)."""
    return max(a.input_voltage_v[0], b.input_voltage_v[0]) <= min(a.input_voltage_v[1],
                                                                 b.input_voltage_v[1])


def _pairs(catalogue: list[str], one_supply_per_joint: bool = True
           ) -> list[tuple[ModelSpec, ModelSpec, float]]:
    specs = [MODELS[m] for m in catalogue]
    single = [s for s in specs if s.axes == 1]
    pairs = [(h, p, h.mass_per_axis_kg + p.mass_per_axis_kg) for h in single for p in single
             if share_supply(h, p) or not one_supply_per_joint]
    pairs += [(d, d, d.mass_kg) for d in specs if d.axes == 2]
    return sorted(pairs, key=lambda t: t[2])


def _geometry(model: TrunkModel, ws: Workspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (S, N+1, 3), head axes and pitch axes (S, N, 3) of every sample."""
    poses = [model.pose(a) for a in ws.angles]
    return (np.array([p.points for p in poses]), np.array([p.head_axes for p in poses]),
            np.array([p.pitch_axes for p in poses]))


@dataclass(frozen=True)
class Beyond:
    """A grid placement no catalogue servo holds: left out of the sizing (out of reach of a
    buildable trunk), with what its feed would need."""

    placement: int  # index into the workspace's placements
    joint: int
    role: str
    torque_nm: float  # what that servo would hold, the strongest catalogue pair there (in
    # this feed, or, when the servos nearer the tip that this feed needs are what overloads
    # the joint, in the kept feed that it then cannot hold)
    fraction: float  # of that servo's stall torque


def size_servos(config: TrunkConfig, model: TrunkModel, ws: Workspace,
                catalogue: list[str] | None = None, one_supply_per_joint: bool = True,
                fit_segments: bool = True) -> Sizing:
    """Choose every joint's servos (tip to root); PlanError (exit 3) when none holds a joint
    in a placement that must be held (a scene's, the user's own: not ``Placement.grid``).
    The benchmark's grid placements are then taken one by one, the least loaded first (the
    root's gravity moment with the config's own servos), each kept when a sizing still holds
    it with everything kept before; one that none holds is out of reach of a trunk of these
    servos (`Sizing.beyond`, with the joint and the torque it would need).
    ``one_supply_per_joint``: a joint's head and pitch servos can share one supply.
    ``fit_segments``: prefer pairs whose bodies fit the segment (`trunkbot.behaviors.fit`).

    The gripper (``config.gripper``: its mass at the tip P_N, its servo on a supply) counts.
    """
    if config.mass.segments_kg is not None:
        raise ConfigError(f"{config.source}: mass.segments_kg: sizing adds the servos' own "
                          f"masses to mass.structure_kg_per_m; remove segments_kg to size")
    names = catalogue or default_catalogue()
    unknown = [m for m in names if m not in MODELS]
    if unknown:
        raise ConfigError(f"unknown servo model {unknown[0]!r} in the catalogue (known: "
                          f"{', '.join(MODELS)})")
    if ws.size == 0:
        raise PlanError("no feed of the workspace could be planned, so there is nothing to "
                        "size against; check that the foods are within reach of this trunk",
                        reason="out_of_reach")
    pairs = _pairs(names, one_supply_per_joint)
    geo = _geometry(model, ws)
    grid = np.array([p.grid for p in ws.placements], dtype=bool)

    def run(mask: np.ndarray) -> Sizing | _Miss:
        return _size(config, ws, geo, np.flatnonzero(mask), pairs, fit_segments)

    everything = run(np.ones(ws.size, dtype=bool))
    if isinstance(everything, Sizing):
        return everything
    kept = ~grid[ws.where]
    best: Sizing | None = None
    if kept.any():
        out = run(kept)
        if isinstance(out, _Miss):
            raise _refusal(config, out, pairs, config.mass.max_load_fraction, fit_segments,
                           one_supply_per_joint)
        best = out
    beyond: list[Beyond] = []
    for p in _least_loaded_first(config, ws, geo, np.flatnonzero(grid)):
        own = ws.where == p
        if not own.any():
            continue  # not planned
        out = run(kept | own)
        if isinstance(out, Sizing):
            kept, best = kept | own, out
        else:
            beyond.append(out.beyond(p, ws.where))
    if best is None:
        raise PlanError(f"no servo of the catalogue holds {config.name} at any placement of "
                        f"the grid; a shorter or thinner trunk would help",
                        reason="unsafe_load")
    return dataclasses.replace(best, beyond=tuple(beyond))


def _least_loaded_first(config: TrunkConfig, ws: Workspace, geo: tuple[np.ndarray, ...],
                        places: np.ndarray) -> list[int]:
    """The placements ``places`` ordered by the largest gravity moment about the root (N·m)
    in their samples, with the config's own servos."""
    points = geo[0]
    masses = segment_masses(config)
    centres = (points[:, :-1] + points[:, 1:]) / 2
    moment = np.einsum("snk,n->sk", np.cross(centres - points[:, :1], G), masses)
    moment += np.cross(points[:, -1] - points[:, 0], tip_mass(config) * G)
    moment += np.cross(ws.payload_at - points[:, 0], ws.payload_kg[:, None] * G)
    size = np.linalg.norm(moment, axis=1)
    worst = {int(p): float(size[ws.where == p].max(initial=0.0)) for p in places}
    return sorted(worst, key=lambda p: (worst[p], p))


@dataclass(frozen=True)
class _Miss:
    """Joint ``joint`` that no pair holds, over the samples ``keep``: its gravity torque per
    sample (``base``, N·m) and per kg the pair adds (``per_kg``), head and pitch."""

    joint: int
    keep: np.ndarray
    base: list[np.ndarray]
    per_kg: list[np.ndarray]
    pairs: list[tuple[ModelSpec, ModelSpec, float]]
    limit: float

    def strongest(self) -> tuple[ModelSpec, ModelSpec, float]:
        return max(self.pairs, key=lambda t: min(t[0].stall_torque_nm, t[1].stall_torque_nm))

    def beyond(self, placement: int, where: np.ndarray) -> Beyond:
        """What the strongest pair would hold in ``placement``'s samples."""
        head, pitch, added = self.strongest()
        own = where[self.keep] == placement
        tau = [np.abs(self.base[r] + added * self.per_kg[r]) for r in range(2)]
        frac = [tau[0] / head.stall_torque_nm, tau[1] / pitch.stall_torque_nm]
        both = np.maximum(frac[0], frac[1])
        worst = np.where(own, both, -1.0)
        if worst.max() <= self.limit:
            # its own poses are held, but the servos nearer the tip that it needs make this
            # joint too weak for another kept feed: name that one's need
            worst = both
        s = int(np.argmax(worst))
        r = int(frac[1][s] > frac[0][s])
        return Beyond(placement, self.joint, ROLES[r], float(tau[r][s]), float(frac[r][s]))


def _size(config: TrunkConfig, ws: Workspace, geo: tuple[np.ndarray, ...], keep: np.ndarray,
          pairs: list[tuple[ModelSpec, ModelSpec, float]], fit_segments: bool
          ) -> Sizing | _Miss:
    """One pass from the tip to the root over the samples ``keep``: the sizing, or the first
    joint that no pair holds."""
    tip_mass_kg = tip_mass(config)
    limit = config.mass.max_load_fraction
    n = config.n_joints
    structure = config.mass.structure_kg_per_m * np.asarray(config.lengths_m, dtype=float)
    points, head_axes, pitch_axes = (a[keep] for a in geo)
    centres = (points[:, :-1] + points[:, 1:]) / 2  # (S, N, 3)
    # moment of everything beyond P_(i+1)'s segment, kept as sums: Σ c_k × F_k and Σ F_k
    fp = ws.payload_kg[keep, None] * G  # (S, 3)
    m_sum = np.cross(ws.payload_at[keep], fp) + np.cross(points[:, -1], tip_mass_kg * G)
    f_sum = fp + tip_mass_kg * G
    masses = np.zeros(n)
    chosen: list[AxisChoice] = []
    for i in range(n - 1, -1, -1):
        p_i = points[:, i]
        beyond = m_sum - np.cross(p_i, f_sum)  # (S, 3) about P_i, segment i not yet included
        arm = np.cross(centres[:, i] - p_i, G)  # (S, 3) per kg in segment i
        axes = (head_axes[:, i], pitch_axes[:, i])
        base = [np.sum(beyond * a, axis=1) + structure[i] * np.sum(arm * a, axis=1)
                for a in axes]
        per_kg = [np.sum(arm * a, axis=1) for a in axes]
        flesh = 2 * float(min(config.radii_m[i], config.radii_m[i + 1]))
        holding = []
        for head, pitch, added in pairs:
            tau = [base[r] + added * per_kg[r] for r in range(2)]
            frac = [np.abs(tau[0]) / head.stall_torque_nm, np.abs(tau[1]) / pitch.stall_torque_nm]
            worst = max(float(frac[0].max()), float(frac[1].max()))
            if worst <= limit:
                fit = joint_fit(i, float(config.lengths_m[i]), flesh, head.name, pitch.name)
                # fitting first (or the least too short), then the lightest, then the margin
                rank = ((fit.arrangement == TOO_WIDE, round(fit.short_mm, 3))
                        if fit_segments else (False, 0.0))
                holding.append((rank, added, worst, head, pitch, tau, frac))
        if not holding:
            return _Miss(i, keep, base, per_kg, pairs, limit)
        _, added, _, head, pitch, tau, frac = min(holding, key=lambda h: h[:3])
        masses[i] = structure[i] + added
        for r, spec in enumerate((head, pitch)):
            s = int(np.argmax(frac[r]))
            chosen.append(AxisChoice(i, ROLES[r], spec.name, spec.mass_per_axis_kg,
                                     float(frac[r][s]), float(abs(tau[r][s])), int(keep[s])))
        f_i = masses[i] * G
        m_sum = m_sum + np.cross(centres[:, i], f_i)
        f_sum = f_sum + f_i
    chosen.sort(key=lambda a: (a.joint, ROLES.index(a.role)))
    extra = []
    if config.gripper is not None:
        g = MODELS[config.gripper.model]
        # it holds at Goal Current: that, not a load fraction, is what it draws
        extra.append(AxisChoice(n, "gripper", g.name, config.gripper.mass_kg,
                                config.gripper.goal_current_ma / 1000 / g.stall_current_a,
                                0.0, -1))
    return Sizing(tuple(chosen), masses, supplies(chosen + extra), limit, tip_mass_kg)


def _refusal(config: TrunkConfig, miss: _Miss, pairs: list[tuple[ModelSpec, ModelSpec, float]],
             limit: float, fit_segments: bool = False, one_supply_per_joint: bool = False
             ) -> PlanError:
    joint, base, per_kg = miss.joint, miss.base, miss.per_kg
    head, pitch, added = miss.strongest()
    need = [float(np.max(np.abs(base[r] + added * per_kg[r]))) for r in range(2)]
    r = int(np.argmax([need[0] / head.stall_torque_nm, need[1] / pitch.stall_torque_nm]))
    spec = (head, pitch)[r]
    return PlanError(
        f"no servo of the catalogue holds joint {joint} of {config.name}: its {ROLES[r]} servo "
        f"must hold {need[r]:.2f} N·m, and the strongest ({spec.name}) gives "
        f"{spec.stall_torque_nm * limit:.2f} N·m at mass.max_load_fraction {limit:.0%}; a "
        f"shorter or thinner trunk (geometry), a lighter frame (mass.structure_kg_per_m) or "
        f"lighter food would help{_lighter_tip(fit_segments, one_supply_per_joint)}",
        reason="unsafe_load")


def _lighter_tip(fit_segments: bool, one_supply_per_joint: bool) -> str:
    """The sizing rules that made the joints nearer the tip heavier, and the flags that relax
    them (each joint's load includes the servos beyond it)."""
    flags = ([("--ignore-fit", "servos that need not fit their segment")] * fit_segments
             + [("--mixed-joints", "a 5 V and a 12 V servo on one joint")] * one_supply_per_joint)
    if not flags:
        return ""
    return ("; or let the joints nearer the tip take lighter servos: " +
            " or ".join(f"{f} ({why})" for f, why in flags))


def supplies(chosen: list[AxisChoice] | tuple[AxisChoice, ...]) -> tuple[Supply, ...]:
    """Group the chosen servos into supplies whose input-voltage ranges overlap (an X330 at
    5 V and an X430/X540 at 12 V cannot share one); each supply runs at the highest rated
    voltage of its models that every one of them accepts."""
    specs = sorted({a.model for a in chosen}, key=lambda m: MODELS[m].rated_voltage_v)
    groups: list[list[str]] = []
    for name in specs:
        lo, hi = MODELS[name].input_voltage_v
        for g in groups:
            g_lo = max(MODELS[m].input_voltage_v[0] for m in g)
            g_hi = min(MODELS[m].input_voltage_v[1] for m in g)
            if max(lo, g_lo) <= min(hi, g_hi):
                g.append(name)
                break
        else:
            groups.append([name])
    out = []
    for g in groups:
        g_lo = max(MODELS[m].input_voltage_v[0] for m in g)
        g_hi = min(MODELS[m].input_voltage_v[1] for m in g)
        volts = min(max(MODELS[m].rated_voltage_v for m in g), g_hi)
        volts = max(volts, g_lo)
        members = [a for a in chosen if a.model in g]
        # a dual-axis body draws its standby current once, its two motors each their own
        peak = sum(a.worst_load_fraction * MODELS[a.model].stall_current_a
                   + MODELS[a.model].standby_current_a / MODELS[a.model].axes for a in members)
        stall = sum(MODELS[a.model].stall_current_a for a in members)
        out.append(Supply(round(volts, 1), tuple(g), len(members), peak, stall))
    return tuple(out)
