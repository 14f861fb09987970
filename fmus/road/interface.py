"""Variable declarations of the Road FMU (no pythonfmu here): road and
speed-profile outputs and the case parameters (road class, seed, speed
profile), none of them vehicle data.  Defaults are the main job: class D,
seed 1, 120 km/h.
"""

from __future__ import annotations

from ..framework.variables import Var, check_table
from .road import COHERENCE_MODES, ROAD_CLASSES, SPEED_MODES, N_MAX, N_MIN

__all__ = ["VARIABLES"]

KMH = 1.0 / 3.6

VARIABLES = check_table((
    # ------------------------------------------------------------- outputs
    Var("z_left", "output", "m", "Road height under the left wheel (ISO 8855 z, positive up)"),
    Var("z_right", "output", "m", "Road height under the right wheel (ISO 8855 z, positive up)"),
    Var("zdot_left", "output", "m/s",
        "Time rate of the left road height, dz/dx * vehicle_speed"),
    Var("zdot_right", "output", "m/s",
        "Time rate of the right road height, dz/dx * vehicle_speed"),
    Var("vehicle_speed", "output", "m/s", "Vehicle forward speed v (ISO 8855 x)"),
    Var("vehicle_acceleration", "output", "m/s2", "Vehicle forward acceleration dv/dt"),
    Var("distance", "output", "m",
        "Road position s: start_distance + integral of vehicle_speed from the start time"),
    # ---------------------------------------------------------- parameters
    Var("road_class", "parameter", "1",
        "ISO 8608 class (geometric-mean Gd(n0) = 16e-6 * 4^i m^3, i = 0 for A) or 'none' (flat)",
        start="D", kind="String", choices=ROAD_CLASSES),
    Var("seed", "parameter", "1", "Seed of the random phases (numpy default_rng); 1 = the shipped case", start=1,
        kind="Integer", min=0, max=2 ** 31 - 1),
    Var("coherence", "parameter", "1",
        "Left/right tracks: 'coherent' (isotropic, gamma = Omega B K1(Omega B)) or "
        "'independent'", start="coherent", kind="String", choices=COHERENCE_MODES),
    Var("track_width", "parameter", "m", "Track width B between left and right wheel paths",
        start=1.5, min=0.0, max=10.0, exclusive_min=True),
    Var("profile_length", "parameter", "m",
        "Period L of the generated profile; the road repeats after L (keep it longer than "
        "the distance travelled)", start=4000.0, min=1.0 / N_MIN, max=1e7),
    Var("profile_spacing", "parameter", "m",
        "Grid spacing of the precomputed profile (cubic Hermite in between)", start=0.05,
        min=0.0, max=0.5 / N_MAX, exclusive_min=True),
    Var("start_distance", "parameter", "m", "Road position s at the start time", start=0.0),
    Var("speed_mode", "parameter", "1",
        "'constant' (vehicle_speed = speed) or 'ramp' (v_start -> v_end at acceleration)",
        start="constant", kind="String", choices=SPEED_MODES),
    Var("speed", "parameter", "m/s", "Constant speed (speed_mode 'constant'); 120 km/h",
        start=120.0 * KMH, min=0.0),
    Var("v_start", "parameter", "m/s", "Ramp start speed (speed_mode 'ramp'); 40 km/h",
        start=40.0 * KMH, min=0.0),
    Var("v_end", "parameter", "m/s", "Ramp end speed, held after the ramp; 140 km/h",
        start=140.0 * KMH, min=0.0),
    Var("acceleration", "parameter", "m/s2",
        "Ramp acceleration; sign of v_end - v_start (any if they are equal)", start=1.0),
    Var("ramp_start_time", "parameter", "s",
        "Absolute time at which the ramp starts (v_start before)", start=0.0),
))
