"""The seed paper's Lagrange model of the aggregate: parameters, mechanics, forces, integration.

Modules, one job each (each imports only those above it in this list and `hemp_env._pytree`):

- `params`, `params_file`: `AggregateParams` (SI units, sources) and its TOML/YAML files.
- `kinematics`: mass centres, joints, axle and header points of a configuration.
- `lagrangian`: kinetic energy, mass matrix and Coriolis terms by autodiff (the reference).
- `linalg`: unrolled small dense algebra for the hot path.
- `chain`: the same mechanics in closed form (used by the right-hand side).
- `forces`: tyres, traction, turning resistance, crop draft, slope; static axle loads.
- `dynamics`: generalised forces by virtual work and the state derivative.
- `integrators`: RK4 and RKC2 fixed steps (the only copies in the package).
- `simulate`, `reference`: open-loop simulation and the DOP853 reference solution.
- `operating_point`, `trim`, `linearise`: steady straight motion and the linear model about it.
"""
