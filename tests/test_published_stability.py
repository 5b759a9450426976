"""External validation: a published truck-and-trailer example against the classical linear model.

Parameter set: the truck-and-trailer example of B. P. Minaker, "Fundamentals of Vehicle Dynamics
and Modelling: A Textbook for Engineers with Illustrations and Examples", Wiley, 2019, ch. 4
(linear dynamic models), with the values of the author's companion software EoM.jl
(github.com/BPMinaker/EoM.jl, examples/input_ex_truck_trailer.jl, commit 315adc6, defaults):
truck m = 16975/9.81 kg, I = 3508 kg m^2, a = 1.289 m (front axle -> CG), b = 2.885 - a m
(CG -> rear axle), d = 2.7 m (CG -> hitch); trailer mt = 2000 kg, It = 3000 kg m^2, e = 2.5 m
(hitch -> CG), h = 0.5 m (CG -> axle); axle cornering stiffnesses cf = cr = ct = 80 kN/rad.
The author's sample script (github.com/BPMinaker/EoM_samples, truck_trailer.jl, commit 0167d69)
moves the trailer's mass centre back (e = 2.9 m, h = 0.1 m); that variant snakes.

Reference: no critical speed or eigenvalue of this example is quoted here; the book's plots
were not available as text. The reference is the classical linear model that the companion
software builds for the example, written out below (`classical_matrix`): rigid truck at
constant forward speed u, pin hitch, each axle a lateral force -C v_lat / u; states lateral
velocity v and yaw rate r of the truck, articulation angle phi = beta1 - beta2 and its rate.
It is independent of the package (Newton-Euler by hand, not the Lagrangian chain). It gives a
divergent loss of stability at 23.8914 m/s for the default example (a real eigenvalue crosses
zero) and snaking at 18.3988 m/s for the sample variant (a pair crosses at 2.955 rad/s).

Mapping: truck = body 1 (tractor_wheelbase = a + b, l1 = a + d, straight front wheels at the
trim), trailer = body 2 (a2 = e, harvester_axle = e + h); bodies 3 and 4 weigh 1e-6 of their
defaults (their axle loads, hence forces, scale with them; a large cornering coefficient moves
their own modes far from the truck-trailer modes); no crop draft, turning resistance, rolling
resistance (nothing pulls on the hitch; the drive holds the speed exactly) or tyre lag. The
axle loads follow from the geometry (front 8139 N, rear 12106 N with the 1962 N hitch load,
trailer 16350 N) and cornering_coeff = C / N imposes the published stiffnesses. The slip-angle
regularisation speed_eps (0.3 m/s) lowers every stiffness by s = sqrt(1 + eps^2 / u^2), which
the reference applies: without it the eigenvalues differ by 0.3 % at 5 m/s, 0.04 % at 15 m/s,
0.007 % at 30 m/s and the critical speeds by 4e-5 and 7e-5.

Measured agreement: eigenvalues within 2.3e-7 relative (the remainder is bodies 3 and 4,
proportional to their mass factor), critical speeds within 1.1e-7, snaking frequency 1e-8.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
import pytest

import hemp_env
from hemp_env.analysis.linear import linearise
from hemp_env.physics.operating_point import OperatingPoint
from hemp_env.physics.statics import static_axle_loads

TOWED_SCALE = 1e-6  # mass and inertia factor of the hitch mechanism and the trailer body
TOWED_CORNERING = 50.0  # 1/rad: their cornering coefficient, keeps their modes far away
EIGENVALUE_RTOL = 1e-5  # measured 2.3e-7 (bodies 3, 4: proportional to TOWED_SCALE)
SPEED_RTOL = 1e-5  # measured 1.1e-7 on the critical speeds and the snaking frequency
EXTENSIONS_OFF = {"relaxation_length": np.zeros(5), "drawbar_height": 0.0,
                  "load_sensitivity": 0.0, "mass_centre_lateral": np.zeros(4)}
"""Model extensions the classical model lacks (tyre lag, drawbar load transfer, load-sensitive
tyres, lateral mass-centre offsets), switched off where the parameter set has them."""


class TruckTrailer(NamedTuple):
    """The example's parameters (SI), names as in the companion software."""

    a: float = 1.289  # front axle -> truck CG
    b: float = 2.885 - 1.289  # truck CG -> rear axle
    d: float = 2.7  # truck CG -> hitch
    e: float = 2.5  # hitch -> trailer CG
    h: float = 0.5  # trailer CG -> trailer axle
    m: float = 16975 / 9.81  # truck mass
    I: float = 3508.0  # truck yaw inertia  # noqa: E741
    mt: float = 2000.0  # trailer mass
    It: float = 3000.0  # trailer yaw inertia
    cf: float = 80000.0  # front axle cornering stiffness (N/rad)
    cr: float = 80000.0  # rear axle
    ct: float = 80000.0  # trailer axle


DEFAULT = TruckTrailer()
SNAKING = TruckTrailer(e=2.9, h=0.1)


def classical_matrix(c: TruckTrailer, u: float, s: float = 1.0) -> np.ndarray:
    """State matrix (4, 4) of (v, r, phi_dot, phi) at speed u; stiffnesses divided by s.

    Generalised coordinates (Y, psi1, psi2): lateral position of the truck CG and the two
    headings; trailer CG at Y - d psi1 - e psi2. Slip velocities of the axles (left normals)
    are G w + g phi with w = (v, r, phi_dot), v = Y' - u psi1; M S w' = J^T F - M (u r, 0, 0).
    """
    mass = np.array([[c.m + c.mt, -c.mt * c.d, -c.mt * c.e],
                     [-c.mt * c.d, c.I + c.mt * c.d ** 2, c.mt * c.d * c.e],
                     [-c.mt * c.e, c.mt * c.d * c.e, c.It + c.mt * c.e ** 2]])
    jac = np.array([[1.0, c.a, 0.0], [1.0, -c.b, 0.0], [1.0, -c.d, -(c.e + c.h)]])
    slip_w = np.array([[1.0, c.a, 0.0], [1.0, -c.b, 0.0],
                       [1.0, -(c.d + c.e + c.h), c.e + c.h]])
    slip_phi = np.array([0.0, 0.0, u])
    stiffness = np.diag([c.cf, c.cr, c.ct]) / s
    to_q = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, -1.0]])
    lhs = mass @ to_q
    forces_w = -jac.T @ stiffness @ slip_w / u - np.outer(mass[:, 0], [0.0, u, 0.0])
    forces_phi = -jac.T @ stiffness @ slip_phi / u
    A = np.zeros((4, 4))
    A[:3, :3] = np.linalg.solve(lhs, forces_w)
    A[:3, 3] = np.linalg.solve(lhs, forces_phi)
    A[3, 2] = 1.0
    return A


def aggregate(c: TruckTrailer) -> hemp_env.AggregateParams:
    """The example as an aggregate: truck = tractor, trailer = harvester, bodies 3, 4 light."""
    p = hemp_env.AggregateParams.default()
    towed = np.array([1.0, 1.0, TOWED_SCALE, TOWED_SCALE])
    p = p.replace(m=np.array([c.m, c.mt, *np.asarray(p.m)[2:]]) * towed,
                  I=np.array([c.I, c.It, *np.asarray(p.I)[2:]]) * towed,
                  a=np.array([c.a, c.e, *np.asarray(p.a)[2:]]),
                  l=np.array([c.a + c.d, *np.asarray(p.l)[1:]]),
                  tractor_wheelbase=c.a + c.b, harvester_axle=c.e + c.h,
                  turn_resistance_arm=np.zeros(4), stalk_p0=0.0, stalk_p1=0.0,
                  rolling_resistance=0.0)
    p = p.replace(**{k: v for k, v in EXTENSIONS_OFF.items() if k in p.field_names()})
    loads = np.asarray(static_axle_loads(p))
    coeff = np.full(5, TOWED_CORNERING)
    coeff[:3] = np.array([c.cf, c.cr, c.ct]) / loads[:3]
    return p.replace(cornering_coeff=coeff)


@pytest.fixture(scope="module")
def shape_spectrum():
    """Eigenvalues of the package's shape system (9,) at (parameters, speed), compiled once."""
    compiled = jax.jit(linearise)

    def spectrum(p: hemp_env.AggregateParams, u: float) -> np.ndarray:
        lin = compiled(p, OperatingPoint(speed=u))
        assert float(lin.trim.residual) < 1e-9 and abs(float(lin.trim.alpha)) < 1e-12
        return np.linalg.eigvals(np.asarray(lin.A_shape))

    return spectrum


def reference_spectrum(c: TruckTrailer, u: float, eps: float) -> np.ndarray:
    return np.linalg.eigvals(classical_matrix(c, u, np.sqrt(1.0 + (eps / u) ** 2)))


def critical_speed(growth, low: float, high: float, tol: float = 1e-10) -> float:
    """Speed in (low, high) where growth(speed) changes sign from negative to positive."""
    assert growth(low) < 0.0 < growth(high)
    while high - low > tol * high:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if growth(mid) < 0.0 else (low, mid)
    return 0.5 * (low + high)


def least_stable(eigenvalues: np.ndarray) -> complex:
    return complex(eigenvalues[np.argmax(eigenvalues.real)])


def test_mapping_gives_the_example_loads_and_stiffnesses():
    """The mapping reproduces the example's axle loads and cornering stiffnesses."""
    p = aggregate(DEFAULT)
    loads = np.asarray(static_axle_loads(p))
    g, c = float(p.gravity), DEFAULT
    hitch = c.mt * g * c.h / (c.e + c.h)
    front = (c.m * g * c.b - hitch * (c.d - c.b)) / (c.a + c.b)
    np.testing.assert_allclose(loads[:3], [front, c.m * g + hitch - front,
                                           c.mt * g - hitch], rtol=1e-6)  # bodies 3, 4 add 1e-7
    np.testing.assert_allclose(np.asarray(p.cornering_coeff)[:3] * loads[:3],
                               [c.cf, c.cr, c.ct], rtol=1e-12)


@pytest.mark.parametrize("speed", [5.0, 15.0, 30.0])
def test_lateral_eigenvalues_are_the_classical_models(shape_spectrum, speed):
    """Each of the reference's four eigenvalues is one of the package's shape eigenvalues."""
    p = aggregate(DEFAULT)
    eigenvalues = shape_spectrum(p, speed)
    for z in reference_spectrum(DEFAULT, speed, float(p.speed_eps)):
        nearest = eigenvalues[np.argmin(np.abs(eigenvalues - z))]
        assert abs(nearest - z) < EIGENVALUE_RTOL * abs(z)


@pytest.mark.parametrize(("vehicle", "expected"), [(DEFAULT, 23.8914), (SNAKING, 18.3988)],
                         ids=["divergent", "snaking"])
def test_critical_speed_is_the_classical_models(shape_spectrum, vehicle, expected):
    """Default example: a real eigenvalue crosses zero; trailer mass centre moved back: a
    complex pair crosses (snaking), at the reference's frequency."""
    p = aggregate(vehicle)
    eps = float(p.speed_eps)
    reference = critical_speed(
        lambda u: least_stable(reference_spectrum(vehicle, u, eps)).real, 10.0, 60.0)
    package = critical_speed(lambda u: least_stable(shape_spectrum(p, u)).real, 10.0, 60.0)
    assert reference == pytest.approx(expected, abs=1e-4)
    assert package == pytest.approx(reference, rel=SPEED_RTOL)
    crossing = least_stable(shape_spectrum(p, package))
    reference_crossing = least_stable(reference_spectrum(vehicle, reference, eps))
    assert abs(crossing.imag) == pytest.approx(abs(reference_crossing.imag), rel=SPEED_RTOL,
                                               abs=1e-6)
    assert (abs(crossing.imag) > 1.0) == (vehicle == SNAKING)
