"""Force elements acting on the aggregate, each a small pure function.

Axles are lumped single-track: both wheels of an axle act at the axle centre. Forces are in N,
moments in N m, speeds in m/s. `point_forces` assembles all of them at the points of
`kinematics.force_points`; `dynamics.generalized_forces` turns them into Q by virtual work.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hemp_env.physics.kinematics import AXLE_BODY, align_items, axes, body_first
from hemp_env.physics.linalg import sum_items
from hemp_env.physics.params import N_AXLES, AggregateParams
from hemp_env.physics.statics import static_axle_loads


@dataclasses.dataclass(frozen=True)
class FieldConditions:
    """Operating conditions that vary in the field (inputs to the force elements).

    stalk_density: relative stalk density rho (1 = nominal yield), dimensionless, scalar.
    slope: cross-slope angle theta in rad; positive means the field falls towards -y (right of
        the row direction +x), so gravity pulls each body towards -y with m_i g sin(theta).
    soil_force: extra lateral soil force on each axle along its left normal, (5,) N.
    For a batch, each field may carry a leading batch shape (soil_force (*batch, 5)).
    """

    stalk_density: Any = 1.0
    slope: Any = 0.0
    soil_force: Any = (0.0,) * N_AXLES

    @classmethod
    def nominal(cls) -> FieldConditions:
        """Nominal yield on level ground, no soil disturbance."""
        return cls(jnp.asarray(1.0), jnp.asarray(0.0), jnp.zeros(N_AXLES))


jax.tree_util.register_dataclass(
    FieldConditions, data_fields=["stalk_density", "slope", "soil_force"], meta_fields=[]
)


def kinematic_slip(v_long: jax.Array, v_lat: jax.Array, v_eps: jax.Array,
                   rolling: jax.Array | None = None) -> jax.Array:
    """Slip angle of an axle (rad): atan2(v_lat, sqrt(v_long^2 + v_eps^2)).

    The smooth regularisation v_eps bounds the tyre's lateral damping (stiffness / v_eps) at
    rest, which keeps start from rest integrable, and changes the slip by under 2 % at working
    speed. `rolling`: `rolling_speed(v_long, v_eps)` where the caller has it already.
    """
    rolling = rolling_speed(v_long, v_eps) if rolling is None else rolling
    return jnp.arctan(v_lat / rolling)  # = atan2, denominator > 0


def rolling_speed(v_long: jax.Array, v_eps: jax.Array) -> jax.Array:
    """Regularised rolling speed sqrt(v_long^2 + v_eps^2) of an axle (m/s), > 0."""
    return jnp.sqrt(v_long**2 + v_eps**2)


def side_force(slip: jax.Array, stiffness: jax.Array, normal_load: jax.Array,
               friction: jax.Array) -> jax.Array:
    """Side force F_delta of an axle along its left normal (N) at slip angle `slip` (rad).

    The linear force -stiffness * slip is passed through a tanh so that
    |F| < friction * normal_load.
    """
    limit = friction * normal_load
    return -limit * jnp.tanh(stiffness * slip / limit)


def lateral_tyre_force(v_long: jax.Array, v_lat: jax.Array, stiffness: jax.Array,
                       normal_load: jax.Array, friction: jax.Array, v_eps: jax.Array) -> jax.Array:
    """Steady-state side force (N) of an axle: `side_force` at its `kinematic_slip`."""
    return side_force(kinematic_slip(v_long, v_lat, v_eps), stiffness, normal_load, friction)


def slip_relaxation_rate(tyre_slip: jax.Array, slip: jax.Array, v_long: jax.Array,
                         v_eps: jax.Array, relaxation_length: jax.Array,
                         rolling: jax.Array | None = None) -> jax.Array:
    """d/dt of the transient slip angles (rad/s) of the axles: first-order lag over rolling.

    `sigma d(tyre_slip)/dt = rolling_speed (slip - tyre_slip)`: the side force builds up over
    the relaxation length sigma of rolling distance (Pacejka, Tyre and Vehicle Dynamics, 3rd ed.
    2012, sec. 7.2, the single-contact-point transient model), time constant
    sigma / rolling_speed. Axles with sigma = 0 have no lag (their rate is 0 and their side
    force uses the kinematic slip, see `transient_slip`). `rolling`: as in `kinematic_slip`.
    """
    rolling = rolling_speed(v_long, v_eps) if rolling is None else rolling
    lagged = relaxation_length > 0
    safe = jnp.where(lagged, relaxation_length, 1.0)
    return jnp.where(lagged, rolling * (slip - tyre_slip) / safe, 0.0)


def transient_slip(tyre_slip: jax.Array | None, slip: jax.Array,
                   relaxation_length: jax.Array) -> jax.Array:
    """The slip angle the side force sees: the lagged state where sigma > 0, else `slip`."""
    if tyre_slip is None:
        return slip
    return jnp.where(relaxation_length > 0, tyre_slip, slip)


def drawbar_load_transfer(pull: jax.Array, height: jax.Array, wheelbase: jax.Array
                          ) -> jax.Array:
    """Load (N) moved from the tractor's front to its rear axle by a drawbar pull (N).

    Moment balance of the tractor about its rear contact: the pull acting `height` above the
    ground unloads the front axle by pull * height / wheelbase (quasi-static: the tractor's own
    acceleration is not included).
    """
    return pull * height / wheelbase


def slope_load_ratio(p: AggregateParams, slope: jax.Array, like: jax.Array | None = None
                     ) -> jax.Array:
    """Lateral load transfer ratio r_j = 2 dN_j / N_j of each axle, (5, *batch).

    Each axle carries its share N_j tan(theta) of the down-slope force at the height h of its
    body's mass centre, and its share of a mass centre c to the right of the body axis
    (`mass_centre_lateral`), reacted by a load difference between its wheels over the track
    t_j: dN_j = N_j (h tan(theta) + c) / t_j (rigid bodies, no roll). Clipped to [-1, 1] (a
    wheel lifts). Positive: the right (downhill for theta > 0) wheels carry more. `like` as in
    `force_constants`.
    """
    def per_axle(values: jax.Array) -> jax.Array:
        by_body = body_first(values)
        axle = jnp.stack([by_body[body] for body in AXLE_BODY]) / body_first(p.track_width)
        return axle if like is None else align_items(axle, like)

    ratio = 2.0 * (jnp.tan(slope) * per_axle(p.mass_centre_height)
                   + per_axle(p.mass_centre_lateral))
    return jnp.clip(ratio, -1.0, 1.0)


def load_degression(ratio: jax.Array, sensitivity: jax.Array) -> jax.Array:
    """Factor 1 - kappa r^2 on an axle's cornering stiffness from a lateral load transfer ratio r.

    A wheel's cornering stiffness c N_w (1 - kappa (N_w / N_bar - 1)) is degressive in its load
    N_w (N_bar = N / 2 the even share): with wheel loads N/2 (1 +- r) the two wheels sum to
    c N (1 - kappa r^2), so a lateral transfer lowers the axle's stiffness and an even load
    leaves it at c N.
    """
    return 1.0 - sensitivity * ratio**2


def rolling_resistance_force(v_long: jax.Array, normal_load: jax.Array, coefficient: jax.Array,
                             v_eps: jax.Array) -> jax.Array:
    """Rolling resistance F_rf along the wheel heading (N): -f_r N tanh(v_long / v_eps)."""
    return -coefficient * normal_load * jnp.tanh(v_long / v_eps)


def traction_force(v_long: jax.Array, rear_load: jax.Array, adhesion: jax.Array,
                   no_load_speed: jax.Array, governor_slope: jax.Array) -> jax.Array:
    """Draft force F'_k1 of the driven rear axle along the tractor axis (N).

    Falling governor characteristic `governor_slope * (no_load_speed - v)`, smoothly capped at
    the adhesion limit `adhesion * rear_load` (tanh saturation, also for engine braking).
    """
    limit = adhesion * rear_load
    return limit * jnp.tanh(governor_slope * (no_load_speed - v_long) / limit)


def turning_resistance_moment(yaw_rate: jax.Array, max_moment: jax.Array,
                              rate_eps: jax.Array, speed: jax.Array | float = 0.0,
                              turn_slip_saturation: jax.Array | float = 0.0) -> jax.Array:
    """Moment M_rf opposing a body's yaw rate omega (N m).

    `-max_moment tanh(omega / (rate_eps + turn_slip_saturation |speed|))`. At standstill (or
    with `turn_slip_saturation = 0`, the bore torque law) it reaches the bore torque
    `max_moment` once |omega| exceeds a few `rate_eps`. A rolling tyre resists yawing through
    its turn slip omega / v instead: with `turn_slip_saturation` phi_s > 0 the moment is about
    `max_moment omega / (phi_s |v|)` for small turn slip, so it fades as the wheels roll faster,
    and it saturates at the bore torque when the turn slip reaches about phi_s.
    speed: forward speed of the body's wheels (m/s).
    """
    scale = rate_eps + turn_slip_saturation * jnp.abs(speed)
    return -max_moment * jnp.tanh(yaw_rate / scale)


def stalk_resistance(v_header: jax.Array, width: jax.Array, density: jax.Array,
                     p0: jax.Array, p1: jax.Array, v_eps: jax.Array) -> jax.Array:
    """Hemp stalk pulling resistance P_th along the harvester axis (N, negative = backwards).

    P_th = B rho (p0 + p1 |v|) for forward header speed v, faded to zero at rest by
    tanh(v / v_eps) so that it always opposes the motion.
    """
    return -width * density * (p0 + p1 * jnp.abs(v_header)) * jnp.tanh(v_header / v_eps)


def cross_slope_forces(masses: jax.Array, gravity: jax.Array, slope: jax.Array) -> jax.Array:
    """Down-slope gravity component at each mass centre, (4, 2, *batch) N, towards -y.

    masses: (4, *batch) kg; slope: (*batch,) rad.
    """
    lateral = -masses * gravity * jnp.sin(slope)
    return jnp.stack([jnp.zeros_like(lateral), lateral], axis=1)


def axle_headings(q: jax.Array, alpha: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Wheel forward and left unit vectors of the 5 axles, front one steered by alpha: (5, 2)."""
    e, n = axes(q)
    steer = q[2] + alpha
    front_forward = jnp.stack([jnp.cos(steer), jnp.sin(steer)])
    front_left = jnp.stack([-front_forward[1], front_forward[0]])
    forward = jnp.stack([front_forward] + [e[body] for body in AXLE_BODY[1:]])
    left = jnp.stack([front_left] + [n[body] for body in AXLE_BODY[1:]])
    return forward, left


def _dot(u: jax.Array, v: jax.Array) -> jax.Array:
    """Dot product over the (x, y) axis 1 of (k, 2, *batch) arrays: (k, *batch)."""
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]


def axle_velocities(q: jax.Array, alpha: jax.Array, point_velocity: jax.Array
                    ) -> tuple[jax.Array, jax.Array]:
    """(v_long, v_lat) (5, *batch) m/s: each axle's velocity along its wheels' heading and
    their left normal (front axle steered by alpha)."""
    forward, left = axle_headings(q, alpha)
    axle_velocity = point_velocity[:N_AXLES]
    return _dot(axle_velocity, forward), _dot(axle_velocity, left)


class ForceConstants(NamedTuple):
    """What the force elements need that depends only on parameters and field conditions
    (constant over an integration step, so `force_constants` computes it once per step).

    loads (5, *batch) N: static normal loads of the axles on the slope (before the drawbar
    transfer); stiffness (5, *batch) 1/rad: cornering stiffness per unit load, with the
    cross-slope load degression; gravity (4, 2, *batch) N: cross-slope forces at C1..C4; soil
    (5, *batch) N: soil forces on the axles; turn_limit (4, *batch) N m: saturation of the
    bodies' turning-resistance moments.
    """

    loads: jax.Array
    stiffness: jax.Array
    gravity: jax.Array
    soil: jax.Array
    turn_limit: jax.Array


def force_constants(p: AggregateParams, conditions: FieldConditions,
                    like: jax.Array | None = None) -> ForceConstants:
    """`ForceConstants` of parameters `p` under `conditions`; `like` (6, *batch) aligns
    unbatched per-item parameters with a batch of configurations."""
    def items(values):
        return values if like is None else align_items(values, like)

    loads = items(static_axle_loads(p)) * jnp.cos(conditions.slope)
    body_load = jnp.stack([sum(loads[j] for j in range(N_AXLES) if AXLE_BODY[j] == body)
                           for body in range(4)])
    degression = load_degression(slope_load_ratio(p, conditions.slope, like),
                                 p.load_sensitivity)
    return ForceConstants(
        loads=loads,
        stiffness=items(body_first(p.cornering_coeff)) * degression,
        gravity=cross_slope_forces(items(body_first(p.m)), p.gravity, conditions.slope),
        soil=items(body_first(conditions.soil_force)),
        turn_limit=items(body_first(p.turn_resistance_arm)) * body_load,
    )


class AppliedForces(NamedTuple):
    """Output of `applied_forces` for a state (all with trailing *batch).

    forces (10, 2) N at the force points; moments (4,) N m on the bodies; slip (5,) rad:
    kinematic slip angles of the axles; slip_rate (5,) rad/s: d/dt of the transient slip
    states (zeros without them); drive (): draft force of the driven axle (N); rear_speed ():
    forward speed of the driven axle (m/s).
    """

    forces: jax.Array
    moments: jax.Array
    slip: jax.Array
    slip_rate: jax.Array
    drive: jax.Array
    rear_speed: jax.Array


def applied_forces(p: AggregateParams, q: jax.Array, qd: jax.Array, point_velocity: jax.Array,
                   alpha: jax.Array, conditions: FieldConditions,
                   constants: ForceConstants | None = None,
                   tyre_slip: jax.Array | None = None) -> AppliedForces:
    """All applied forces and moments, and the tyres' slip dynamics.

    Args:
        q, qd: (6, *batch) coordinates and rates.
        point_velocity: (10, 2, *batch) velocities of `kinematics.force_points`.
        alpha: steering angle of the front axle (rad), (*batch,).
        constants: `force_constants(p, conditions, q)`, computed here if not given.
        tyre_slip: (5, *batch) transient slip angles (rad) of the relaxed tyres, or None for
            tyres without lag (side forces at the kinematic slip).
    The normal loads are the static ones plus the drawbar-pull transfer of the towed units'
    resistance (rolling resistance of axles 3-5 and the stalk pull) at this state.
    """
    c = force_constants(p, conditions, q) if constants is None else constants
    forward, left = axle_headings(q, alpha)
    v_long, v_lat = axle_velocities(q, alpha, point_velocity)

    e, _ = axes(q)
    header_speed = _dot(point_velocity[N_AXLES:N_AXLES + 1], e[1:2])[0]
    pull = stalk_resistance(header_speed, p.working_width, conditions.stalk_density,
                            p.stalk_p0, p.stalk_p1, p.speed_eps)
    towed_rolling = rolling_resistance_force(v_long[2:], c.loads[2:], p.rolling_resistance,
                                             p.speed_eps)
    transfer = drawbar_load_transfer(-(sum_items(towed_rolling) + pull), p.drawbar_height,
                                     p.tractor_wheelbase)
    shift = align_items(jnp.asarray([-1.0, 1.0, 0.0, 0.0, 0.0], transfer.dtype), c.loads)
    loads = c.loads + shift * transfer[None]

    rolling = rolling_speed(v_long, p.speed_eps)  # once for the slip and its relaxation
    slip = kinematic_slip(v_long, v_lat, p.speed_eps, rolling)
    sigma = body_first(p.relaxation_length, q)
    side = side_force(transient_slip(tyre_slip, slip, sigma), c.stiffness * loads, loads,
                      p.lateral_friction) + c.soil
    slip_rate = (jnp.zeros_like(slip) if tyre_slip is None else
                 slip_relaxation_rate(tyre_slip, slip, v_long, p.speed_eps, sigma, rolling))
    front_rolling = rolling_resistance_force(v_long[:2], loads[:2], p.rolling_resistance,
                                             p.speed_eps)
    drive = traction_force(v_long[1], loads[1], p.adhesion, p.drive_no_load_speed,
                           p.drive_governor_slope)
    longitudinal = jnp.concatenate([front_rolling[:1], (front_rolling[1] + drive)[None],
                                    towed_rolling])
    axle_forces = longitudinal[:, None] * forward + side[:, None] * left
    header_force = pull * e[1]

    batch = jnp.broadcast_shapes(axle_forces.shape[2:], header_force.shape[1:],
                                 c.gravity.shape[2:])
    forces = jnp.concatenate([jnp.broadcast_to(axle_forces, (N_AXLES, 2) + batch),
                              jnp.broadcast_to(header_force, (1, 2) + batch),
                              jnp.broadcast_to(c.gravity, (4, 2) + batch)], axis=0)
    wheel_speed = v_long[1:]  # tractor: rear axle; towed bodies: their own axle
    moments = turning_resistance_moment(qd[2:6], c.turn_limit, p.turn_rate_eps, wheel_speed,
                                        p.turn_slip_saturation)
    return AppliedForces(forces, moments, slip, slip_rate, drive, v_long[1])


def point_forces(p: AggregateParams, q: jax.Array, qd: jax.Array, point_velocity: jax.Array,
                 alpha: jax.Array, conditions: FieldConditions,
                 constants: ForceConstants | None = None,
                 tyre_slip: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """(forces (10, 2, *batch) N at the force points, moments (4, *batch) N m on the bodies)
    of `applied_forces`."""
    applied = applied_forces(p, q, qd, point_velocity, alpha, conditions, constants, tyre_slip)
    return applied.forces, applied.moments
