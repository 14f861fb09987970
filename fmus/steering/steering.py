r"""Linear steering-column model: plain physics (numpy and scipy only;
shipped inside the Steering FMU, never imports pythonfmu).

Topology (rack -> steering wheel)::

    rack y  ==(rigid, c-factor)==  pinion  --k_i, c_c--  column J_c  --k_t--  wheel J_sw
                                                         ^ EPS assist         |  c_sw to body
                                                         | G * T_t            |  hands: k_h, c_h
                                                                              |  (+ arm inertia J_h)
             |<-------- Suspension FMU (fmus/suspension/steering_gear.py) -->|<-- Steering FMU -->|
                                                                 cut at the torsion bar

The co-simulation cuts the column at the torsion bar, its most compliant
element: the Steering FMU is the *upper column* (:func:`upper_state_space`:
steering wheel, hands, torsion bar, EPS law), driven by the lower-column
angle; the stiff rack-pinion-intermediate-shaft-column chain sits in the
Suspension FMU next to the rack.  :func:`state_space` and
:func:`frequency_response` are the *whole column* driven by the rack, the
reference that both halves together must reproduce.

Sign conventions (ISO 8855 axes: x forward, y left, z up)
--------------------------------------------------------
* Rack displacement ``y`` [m], velocity ``v`` [m/s] and the rack force ``F``
  [N] are positive towards +y (left), as the suspension's ``rack_y``,
  ``rack_vy`` and ``F_rack``.  ``F`` is the force the steering system
  (pinion and rack damping) exerts on the rack.
* Every angle (steering wheel ``theta_sw``, column ``theta_c``, pinion
  ``theta_p``) [rad] is positive counter-clockwise as seen by the driver,
  i.e. positive = steering left (ISO 8855 steering-wheel angle).
* Which way the rack then moves depends on where it sits: for a rack behind
  the front axle (tie rods behind the kingpin axis, as in the shipped BMW E90
  data set: tie-rod outer at x = -0.2 m) a left turn moves the rack towards
  -y (right); for a rack ahead of the axle towards +y.  Hence the pinion
  kinematics ``theta_p = g * y`` with the signed gear ratio

  .. math:: g = \sigma \, 2\pi / c \quad [\mathrm{rad/m}], \qquad
            \sigma = -1 \text{ (rack behind the axle)}, \ +1 \text{ (ahead)},

  c the c-factor [m/rev] (rack travel per pinion revolution).  The sign only
  changes the signs of the angle and torque outputs: the rack force as a
  function of the rack motion contains ``g**2`` and does not depend on it.
* ``steering_torque`` [N m] is the torsion-bar torque
  ``T_t = k_t (theta_sw - theta_c)``: positive when the wheel is twisted left
  relative to the column, i.e. (statically) the torque the driver applies to
  the wheel in the ISO positive (left) sense, as an EPS torque sensor reads it.

Equations of motion (linear, about the straight-ahead operating point)
--------------------------------------------------------------------
.. math::

    T_i &= k_i (g y - \theta_c) + c_c (g v - \dot\theta_c)
        && \text{intermediate shaft + column damping, on the column} \\
    T_t &= k_t (\theta_{sw} - \theta_c) && \text{torsion bar} \\
    J_c \ddot\theta_c &= T_i + (1 + G) T_t && \text{EPS assist } G T_t
        \text{ on the column} \\
    (J_{sw} + J_h) \ddot\theta_{sw} &= -T_t - (c_{sw} + c_h) \dot\theta_{sw}
        - k_h \theta_{sw} && \text{steering wheel, hands} \\
    F &= -g T_i - c_r v && \text{force on the rack}

with J_c, J_sw [kg m^2] column and steering-wheel inertias, k_i, k_t
[N m/rad] intermediate-shaft and torsion-bar rates, c_c [N m s/rad] column
damping (in parallel with the intermediate shaft), c_sw [N m s/rad]
steering-wheel damping to the body (upper column bearings), c_r [N s/m] rack
damping to the body, G [-] the linear EPS assist gain (assist torque
``G * T_t`` on the column, reacting on the body), and the optional driver
hands: arm inertia J_h [kg m^2] moving with the wheel, stiffness k_h [N m/rad]
and damping c_h [N m s/rad] to the body.  Hands-off is
``k_h = c_h = J_h = 0`` (the default).  ``F = -g T_i`` is the pinion torque's
reaction through the rack gear (virtual work ``F dy = -T_i g dy``).  The
rack mass belongs to the suspension model (rigid rack coupling).

With the EPS gain the stiffness matrix is not symmetric, but
``diag(1, sqrt(1 + G))`` makes it symmetric positive definite (the mass and
damping matrices are diagonal), so the model stays stable for any G >= 0.

Upper column (the Steering FMU)
------------------------------
``x = [theta_sw, dtheta_sw]``, inputs ``u = [theta_c, dtheta_c]``
(``column_angle``, ``column_rate``: angle and rate as separate inputs, as a
master delivers them), outputs :data:`OUTPUTS`:

.. math::

    (J_{sw} + J_h) \ddot\theta_{sw} = -k_t (\theta_{sw} - \theta_c)
        - (c_{sw} + c_h) \dot\theta_{sw} - k_h \theta_{sw}, \qquad
    T_{col} = (1 + G) k_t (\theta_{sw} - \theta_c)

``T_col`` (``column_torque``) is what the torsion bar and the EPS motor
exert on the lower column; the steering torque, the column torque and the
wheel acceleration see ``theta_c`` directly, angle and rate do not.

Exact integration over a step (first-order hold)
------------------------------------------------
A master delivers ``y0 = theta_c`` and ``v0 = dtheta_c`` at the start of a
step [t, t + h].  The consistent input over the step is the straight line
``y(tau) = y0 + v0 tau``.  Appending ``y`` and ``v`` to the state
(``y' = v``, ``v' = 0``) makes the input part of an autonomous linear
system, so

.. math::

    \exp\left(\begin{bmatrix} A & B_y & B_v \\ 0 & 0 & 1 \\ 0 & 0 & 0
    \end{bmatrix} h\right) = \begin{bmatrix} \Phi & \Gamma_y & \Gamma_v \\
    0 & 1 & h \\ 0 & 0 & 1 \end{bmatrix},
    \qquad x_{k+1} = \Phi x_k + \Gamma_y y_0 + \Gamma_v v_0

is the exact solution for that input (cached per step size); the flow of
an exactly integrated linear system composes, so splitting a step of a
linear input does not change the result.  For a sinusoid of amplitude Y
and angular frequency w the tangent's displacement error is at most
Y (w h)^2 / 2 and its velocity error Y w (w h) (:func:`foh_error_bound`).

Cubic column motion (input derivatives)
---------------------------------------
A master that sets the first and second time derivatives of
``column_rate`` at the step start (FMI 2.0 ``fmi2SetRealInputDerivatives``;
the FMU declares ``canInterpolateInputs``) makes the column move as
``y(tau) = y0 + v0 tau + a0 tau^2 / 2 + j0 tau^3 / 6``; the same
construction with the polynomial states ``y, v, a, j`` gives the exact step
``x+ = Phi x + Gamma_y y0 + Gamma_v v0 + Gamma_a a0 + Gamma_j j0``.
Without derivatives (``a0 = j0 = 0``) this is the tangent line above.
Nothing depends on them: the torsion bar is soft enough for a held input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.linalg import expm

__all__ = ["SteeringParameters", "SteeringParameterError", "StateSpace", "INPUTS", "OUTPUTS",
           "STATES", "FEEDTHROUGH_STRUCTURE", "gear_ratio", "state_space", "upper_state_space",
           "frequency_response", "foh_error_bound", "SteeringIntegrator", "FULL_STATES",
           "FULL_INPUTS", "FULL_OUTPUTS"]

#: Inputs of the upper column (the Steering FMU), names, units and meaning:
#: the lower-column angle below the torsion bar, from the Suspension.
INPUTS = (("column_angle", "rad", "lower-column angle theta_c below the torsion bar, positive "
                                  "left (the Suspension's column_angle)"),
          ("column_rate", "rad/s", "lower-column angular velocity, positive left (the "
                                   "Suspension's column_rate)"))

#: Outputs of the upper column (the Steering FMU uses the same names).
OUTPUTS = (("steering_torque", "N.m", "torsion-bar torque k_t (theta_sw - theta_c), positive "
                                      "left (counter-clockwise seen by the driver)"),
           ("column_torque", "N.m", "torque on the lower column from the torsion bar and the "
                                    "EPS assist, (1 + G) k_t (theta_sw - theta_c), positive left"),
           ("steering_wheel_angle", "rad", "steering-wheel angle, positive left (ISO 8855)"),
           ("steering_wheel_rate", "rad/s", "steering-wheel angular velocity, positive left"),
           ("steering_wheel_acceleration", "rad/s2",
            "steering-wheel angular acceleration, positive left"))

STATES = ("theta_sw", "dtheta_sw")

#: Structural direct feedthrough of the upper column (output -> inputs),
#: valid for every parameter set: what the torsion bar transmits.
FEEDTHROUGH_STRUCTURE = {"steering_torque": ["column_angle"], "column_torque": ["column_angle"],
                         "steering_wheel_angle": [], "steering_wheel_rate": [],
                         "steering_wheel_acceleration": ["column_angle"]}

#: The whole column driven by the rack (:func:`state_space`): states,
#: inputs and outputs.
FULL_STATES = ("theta_c", "theta_sw", "dtheta_c", "dtheta_sw")
FULL_INPUTS = ("rack_y", "rack_vy")
FULL_OUTPUTS = ("F_rack", "steering_torque", "steering_wheel_angle", "steering_wheel_rate",
                "steering_wheel_acceleration")


class SteeringParameterError(ValueError):
    """A steering parameter is not physical (name, value and range in the
    message)."""


@dataclass(frozen=True)
class SteeringParameters:
    """Steering-column parameters (SI units): a vehicle's ``[steering]``
    values (e.g. the FMUs' parameter start values, which are the shipped
    data set); no vehicle value has a default here, so none is copied.
    The gear fields (column inertia to rack side) are used only by the
    whole-column reference (:func:`state_space`, :func:`frequency_response`)
    and may be left None for the upper column; the driver's hands default
    to hands-off.

    Attributes
    ----------
    wheel_inertia : float
        Steering-wheel inertia J_sw [kg m^2], > 0.
    column_inertia : float
        Column inertia J_c [kg m^2] (column, EPS motor reflected), > 0.
    torsion_bar : float
        Torsion-bar rate k_t [N m/rad], > 0.
    intermediate_shaft : float
        Intermediate-shaft rate k_i [N m/rad], > 0.
    c_factor : float
        Rack travel per pinion revolution c [m/rev], > 0.
    wheel_damping : float
        Steering-wheel damping to the body c_sw [N m s/rad], >= 0.
    column_damping : float
        Column damping c_c [N m s/rad], in parallel with k_i, >= 0.
    rack_damping : float
        Rack damping to the body c_r [N s/m], >= 0.
    eps_gain : float
        Linear EPS assist gain G [-] (assist = G * torsion-bar torque), >= 0.
    hand_stiffness, hand_damping, hand_inertia : float
        Driver hands: k_h [N m/rad], c_h [N m s/rad], arm inertia J_h
        [kg m^2], all >= 0 (0 = hands-off).
    rack_behind_axle : bool
        True: a left turn moves the rack towards -y (rack behind the front
        axle, the shipped geometry); False: towards +y.
    """

    wheel_inertia: float
    torsion_bar: float
    wheel_damping: float
    eps_gain: float
    column_inertia: float | None = None
    intermediate_shaft: float | None = None
    c_factor: float | None = None
    column_damping: float | None = None
    rack_damping: float | None = None
    rack_behind_axle: bool | None = None
    hand_stiffness: float = 0.0
    hand_damping: float = 0.0
    hand_inertia: float = 0.0

    _POSITIVE = ("wheel_inertia", "column_inertia", "torsion_bar", "intermediate_shaft",
                 "c_factor")
    #: The fields of the steering gear below the torsion bar.
    GEAR = ("column_inertia", "intermediate_shaft", "c_factor", "column_damping",
            "rack_damping", "rack_behind_axle")

    def __post_init__(self):
        for f in fields(self):
            x = getattr(self, f.name)
            if f.name == "rack_behind_axle" or (x is None and f.name in self.GEAR):
                continue
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise SteeringParameterError(f"steering parameter {f.name} = {x!r} is not a "
                                             "finite number")
            if f.name in self._POSITIVE and not x > 0.0:
                raise SteeringParameterError(f"steering parameter {f.name} = {x!r} is out of "
                                             "range: allowed (0, inf)")
            if x < 0.0:
                raise SteeringParameterError(f"steering parameter {f.name} = {x!r} is out of "
                                             "range: allowed [0, inf)")


@dataclass(frozen=True)
class StateSpace:
    """Continuous state space ``x' = A x + B u``, ``y = C x + D u`` (plain
    numpy) with the names of its states, inputs and outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple
    inputs: tuple
    outputs: tuple


def _whole(p: SteeringParameters) -> SteeringParameters:
    missing = [f for f in p.GEAR if getattr(p, f) is None]
    if missing:
        raise SteeringParameterError("the whole-column model needs the steering-gear "
                                     f"parameters {', '.join(missing)}")
    return p


def gear_ratio(p: SteeringParameters) -> float:
    """Signed pinion angle per rack displacement g = sigma 2 pi / c [rad/m]."""
    p = _whole(p)
    return (-1.0 if p.rack_behind_axle else 1.0) * 2.0 * math.pi / p.c_factor


def state_space(p: SteeringParameters) -> StateSpace:
    """The continuous state space of the whole column driven by the rack
    (the reference for the two halves; see the module docstring).

    Parameters
    ----------
    p : SteeringParameters
        With the gear fields.

    Returns
    -------
    StateSpace
        ``A`` (4x4), ``B`` (4x2), ``C`` (5x4), ``D`` (5x2); states
        :data:`FULL_STATES`, inputs ``rack_y`` [m], ``rack_vy`` [m/s];
        outputs :data:`FULL_OUTPUTS`.
    """
    g = gear_ratio(p)
    ki, kt, cc = p.intermediate_shaft, p.torsion_bar, p.column_damping
    jc, jw = p.column_inertia, p.wheel_inertia + p.hand_inertia
    cw, kh, a = p.wheel_damping + p.hand_damping, p.hand_stiffness, 1.0 + p.eps_gain
    A = np.array([[0.0, 0.0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [-(ki + a * kt) / jc, a * kt / jc, -cc / jc, 0.0],
                  [kt / jw, -(kt + kh) / jw, 0.0, -cw / jw]])
    B = np.array([[0.0, 0.0],
                  [0.0, 0.0],
                  [ki * g / jc, cc * g / jc],
                  [0.0, 0.0]])
    C = np.array([[g * ki, 0.0, g * cc, 0.0],        # F = -g T_i - c_r v
                  [-kt, kt, 0.0, 0.0],               # T_t
                  [0.0, 1.0, 0.0, 0.0],              # theta_sw
                  [0.0, 0.0, 0.0, 1.0],              # dtheta_sw
                  A[3]])                             # ddtheta_sw
    D = np.array([[-g * g * ki, -g * g * cc - p.rack_damping],
                  [0.0, 0.0],
                  [0.0, 0.0],
                  [0.0, 0.0],
                  B[3]])
    return StateSpace(A, B, C, D, FULL_STATES, FULL_INPUTS, FULL_OUTPUTS)


def upper_state_space(p: SteeringParameters) -> StateSpace:
    """The upper column above the torsion bar, driven by the lower-column
    angle: the Steering FMU's model.

    ``(J_sw + J_h) theta_sw'' = -T_t - (c_sw + c_h) theta_sw' - k_h theta_sw``
    with ``T_t = k_t (theta_sw - theta_c)``; outputs :data:`OUTPUTS`, the
    column torque ``(1 + G) T_t`` among them.  Only the fields of the upper
    column are used (wheel, hands, torsion bar, EPS gain).

    Returns
    -------
    StateSpace
        ``A`` (2x2), ``B`` (2x2), ``C`` (5x2), ``D`` (5x2); states
        :data:`STATES`, inputs :data:`INPUTS` (``column_angle`` [rad],
        ``column_rate`` [rad/s]).
    """
    kt, a = p.torsion_bar, 1.0 + p.eps_gain
    jw = p.wheel_inertia + p.hand_inertia
    cw, kh = p.wheel_damping + p.hand_damping, p.hand_stiffness
    A = np.array([[0.0, 1.0],
                  [-(kt + kh) / jw, -cw / jw]])
    B = np.array([[0.0, 0.0],
                  [kt / jw, 0.0]])
    C = np.array([[kt, 0.0],
                  [a * kt, 0.0],
                  [1.0, 0.0],
                  [0.0, 1.0],
                  A[1]])
    D = np.array([[-kt, 0.0],
                  [-a * kt, 0.0],
                  [0.0, 0.0],
                  [0.0, 0.0],
                  B[1]])
    return StateSpace(A, B, C, D, STATES, tuple(n for n, _, _ in INPUTS),
                      tuple(n for n, _, _ in OUTPUTS))


def frequency_response(p: SteeringParameters, f_hz) -> dict:
    r"""Analytic frequency response per unit rack displacement, from the
    2-DOF equations in closed form (independent of :func:`state_space`).

    For ``y = Y e^{j w t}`` (so ``v = j w y``), with ``s = j w``,
    ``Z_c = J_c s^2 + c_c s + k_i + (1+G) k_t``,
    ``Z_w = (J_sw + J_h) s^2 + (c_sw + c_h) s + k_t + k_h`` and
    ``Delta = Z_c Z_w - (1+G) k_t^2``::

        theta_c  = (k_i + c_c s) g Z_w / Delta
        theta_sw = (k_i + c_c s) g k_t / Delta

    Parameters
    ----------
    p : SteeringParameters
        With the gear fields.
    f_hz : float or array_like
        Frequencies [Hz].

    Returns
    -------
    dict
        Output name (:data:`OUTPUTS`) -> complex array: ``F_rack`` [N/m],
        ``steering_torque`` [N m/m], ``steering_wheel_angle`` [rad/m],
        ``steering_wheel_rate`` [rad/s/m], ``steering_wheel_acceleration``
        [rad/s^2/m].
    """
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    g = gear_ratio(p)
    a = 1.0 + p.eps_gain
    kt = p.torsion_bar
    drive = (p.intermediate_shaft + p.column_damping * s) * g
    zc = p.column_inertia * s**2 + p.column_damping * s + p.intermediate_shaft + a * kt
    zw = ((p.wheel_inertia + p.hand_inertia) * s**2 + (p.wheel_damping + p.hand_damping) * s
          + kt + p.hand_stiffness)
    delta = zc * zw - a * kt * kt
    th_c = drive * zw / delta
    th_w = drive * kt / delta
    t_i = p.intermediate_shaft * (g - th_c) + p.column_damping * s * (g - th_c)
    return {"F_rack": -g * t_i - p.rack_damping * s,
            "steering_torque": kt * (th_w - th_c),
            "steering_wheel_angle": th_w,
            "steering_wheel_rate": s * th_w,
            "steering_wheel_acceleration": s * s * th_w}


def foh_error_bound(f_hz, h):
    """Worst-case relative errors of the tangent input for a sinusoidal rack
    motion of frequency ``f_hz`` [Hz] sampled every ``h`` [s]: displacement
    ``(w h)^2 / 2`` (relative to Y) and velocity ``w h`` (relative to w Y)."""
    wh = 2.0 * math.pi * f_hz * h
    return 0.5 * wh * wh, wh


class SteeringIntegrator:
    """Exact integration of :func:`upper_state_space` for a lower column
    moving as a cubic over each step (the tangent line when its angular
    acceleration and jerk are zero).

    Parameters
    ----------
    p : SteeringParameters

    Attributes
    ----------
    ss : StateSpace
    x : ndarray, shape (2,)
        State ``[theta_sw, dtheta_sw]`` (starts at rest, straight ahead).
    """

    def __init__(self, p: SteeringParameters):
        self.p = p
        self.ss = upper_state_space(self.p)
        self.x = np.zeros(len(STATES))
        self._cache = {}

    def step_matrix(self, h: float) -> np.ndarray:
        """``[Phi, Gamma_y, Gamma_v, Gamma_a, Gamma_j]`` (2x6) for step ``h``
        [s], cached: ``x+ = Phi x + Gamma_y y0 + Gamma_v v0 + Gamma_a a0 +
        Gamma_j j0`` for the column motion ``theta_c = y0 + v0 tau + a0
        tau^2 / 2 + j0 tau^3 / 6``.

        The rate is scaled by ``1 / w0`` (``w0`` the wheel's natural
        frequency on the torsion bar) before the matrix exponential: this
        balances ``A`` and keeps ``expm`` accurate for steps of many
        seconds."""
        m = self._cache.get(h)
        if m is None:
            n = self.ss.A.shape[0]
            w0 = math.sqrt(-self.ss.A[1, 0])
            S = np.array([1.0, 1.0 / w0])
            blocks = []
            # Phi, Gamma_y, Gamma_v from the tangent-line exponential alone,
            # Gamma_a, Gamma_j from the cubic one: for long steps (w0 h >> 1)
            # the cubic chain's (w0 h)^3 entries would cost the other blocks
            # their accuracy in the scaling and squaring.
            for R, cols in ((np.ones(2), slice(0, n + 2)),
                            (w0 ** -np.arange(4.0), slice(n + 2, n + 4))):
                m_poly = len(R)
                E = np.zeros((n + m_poly, n + m_poly))
                E[:n, :n] = self.ss.A * S[:, None] / S[None, :]
                E[:n, n:n + 2] = self.ss.B * S[:, None] / R[None, :2]
                for k in range(m_poly - 1):     # y' = v, v' = a, a' = j, j' = 0
                    E[n + k, n + k + 1] = R[k] / R[k + 1]
                F = expm(E * h)[:n, :]
                F[:, :n] *= S[None, :]
                F[:, n:] *= R[None, :]
                F /= S[:, None]
                blocks.append(F[:, cols])
            F = np.hstack(blocks)
            m = self._cache[h] = np.ascontiguousarray(F)
        return m

    def advance(self, y0: float, v0: float, h: float, a0: float = 0.0,
                j0: float = 0.0) -> np.ndarray:
        """Integrate ``x`` over ``h`` [s] for ``theta_c = y0 + v0 tau + a0
        tau^2 / 2 + j0 tau^3 / 6`` (column angle [rad], rate [rad/s],
        acceleration [rad/s^2], jerk [rad/s^3] at the step start); returns
        it."""
        m = self.step_matrix(h)
        self.x = m[:, :2] @ self.x + m[:, 2] * y0 + m[:, 3] * v0 + m[:, 4] * a0 + m[:, 5] * j0
        return self.x

    def outputs(self, y: float, v: float) -> np.ndarray:
        """Outputs (:data:`OUTPUTS` order) for the state and the column angle
        ``y`` [rad] and rate ``v`` [rad/s]."""
        return self.ss.C @ self.x + self.ss.D[:, 0] * y + self.ss.D[:, 1] * v
