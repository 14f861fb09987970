"""Vehicle data set: loading, round trip, mirroring and every bad-data error
(each names the key or body and the allowed range)."""

from __future__ import annotations

import copy
import re
import warnings

import numpy as np
import pytest

from fmus.suspension.mcpherson import build_suspension, mirror
from fmus.suspension.multibody import Body, Model, MultibodyError, Spherical
from fmus.suspension.vehicle import (
    SCHEMA,
    VehicleError,
    default_vehicle,
    default_vehicle_path,
    dump_vehicle,
    load_vehicle,
    to_toml,
)


@pytest.fixture(scope="module")
def default():
    return default_vehicle()


@pytest.fixture
def shipped_text():
    with open(default_vehicle_path(), encoding="utf-8") as fh:
        return fh.read()


def write(tmp_path, text, name="vehicle.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def modified(tmp_path, default, key, value):
    """A data-set file with one value replaced (written by the TOML writer)."""
    data = copy.deepcopy(default)
    *parents, last = key.split(".")
    node = data
    for p in parents:
        node = node[p]
    node[last] = value
    return write(tmp_path, to_toml(data))


def load_error(path):
    with pytest.raises(VehicleError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert "\n" not in msg, msg
    assert str(path) in msg, f"message does not name the file: {msg}"
    return msg


# ---------------------------------------------------------------- good data
def test_default_loads_and_builds(default):
    def keys(d, prefix=""):
        for k, v in d.items():
            yield from keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]

    assert sorted(keys(default)) == sorted(SCHEMA)
    sus = build_suspension(default, "standing")
    asm = sus.model.assemble()
    assert sus.model.n == 48
    assert len(sus.model.bodies) == 8
    assert asm.Phi_q.shape == (25, 48)
    assert np.linalg.matrix_rank(asm.Phi_q) == 25  # 23 independent coordinates
    for cond in ("rolling", "spmd"):
        build_suspension(default, cond)


def test_dump_verbatim_and_round_trip(tmp_path, default, shipped_text):
    path = tmp_path / "dumped.toml"
    dump_vehicle(path)
    assert path.read_text(encoding="utf-8") == shipped_text
    assert load_vehicle(path) == default


def test_writer_round_trip(tmp_path, default):
    path = tmp_path / "written.toml"
    dump_vehicle(path, default)  # regenerated from SCHEMA, with comments
    assert load_vehicle(path) == default
    text = path.read_text(encoding="utf-8")
    assert "source:" in text and "[N/m]" in text


def test_right_side_is_mirrored(default):
    sus = build_suspension(default, "standing")
    mdl = sus.model
    ref = mdl.ref
    T = np.diag([1.0, -1.0, 1.0])
    # named points of the two sides
    for attr in ("wheel_centre", "contact_patch", "ball_joint", "top_mount"):
        pl = ref.point(getattr(sus.sides["left"], attr))
        pr = ref.point(getattr(sus.sides["right"], attr))
        np.testing.assert_allclose(pr, T @ pl, atol=1e-12, err_msg=attr)
    # every hardpoint in the data set, through the joints' markers
    joints = {j.name: j for j in mdl.joints}
    for base in ("ball_joint", "tie_rod_outer", "tie_rod_inner"):
        jl, jr = joints[f"{base}_left"], joints[f"{base}_right"]
        for a in ("mi", "mj"):
            np.testing.assert_allclose(ref.point(getattr(jr, a)), T @ ref.point(getattr(jl, a)),
                                       atol=1e-12, err_msg=base)
    hp = default["hardpoints"]
    np.testing.assert_allclose(ref.point(joints["tie_rod_inner_right"].mi),
                               np.array(hp["tie_rod_inner_m"]) * [1, -1, 1])
    np.testing.assert_allclose(mirror(hp["lower_ball_joint_m"], "right"),
                               ref.point(joints["ball_joint_right"].mi))
    # bodies: centres of mass and inertia tensors mirrored
    for part in ("knuckle", "lower_arm", "tie_rod"):
        bl = mdl.bodies[mdl.index[f"{part}_left"]]
        br = mdl.bodies[mdl.index[f"{part}_right"]]
        assert bl.mass == br.mass
        np.testing.assert_allclose(br.position, T @ bl.position, atol=1e-12)
        np.testing.assert_allclose(br.inertia, T @ bl.inertia @ T, atol=1e-12)
    # the whole model is mirror symmetric: S M S = M, S K S = K
    asm = mdl.assemble()
    S = sus.mirror_operator()
    np.testing.assert_allclose(S @ asm.M @ S, asm.M, atol=1e-9)
    np.testing.assert_allclose(S @ asm.K @ S, asm.K, atol=1e-6 * np.abs(asm.K).max())


# ---------------------------------------------------------------- bad files
def test_missing_file(tmp_path):
    path = tmp_path / "no_such_vehicle.toml"
    msg = load_error(path)
    assert "not found" in msg


def test_garbled_toml(tmp_path):
    path = write(tmp_path, "[hardpoints\nwheel_centre_m = [0.0, 0.75\n")
    msg = load_error(path)
    assert "not valid TOML" in msg
    assert re.search(r"line \d+", msg), msg  # says where


def test_unknown_key(tmp_path, shipped_text):
    text = shipped_text.replace("[spring]\n", "[spring]\nrate_N_per_mm = 29.77\n", 1)
    msg = load_error(write(tmp_path, text))
    assert "unknown key" in msg and "spring.rate_N_per_mm" in msg


def test_unknown_section(tmp_path, shipped_text):
    msg = load_error(write(tmp_path, shipped_text + "\n[rear_axle]\nmass_kg = 40.0\n"))
    assert "unknown key" in msg and "rear_axle.mass_kg" in msg


def test_missing_key(tmp_path, shipped_text):
    text = re.sub(r"(?m)^preload_N = .*\n", "", shipped_text, count=1)
    assert text != shipped_text
    msg = load_error(write(tmp_path, text))
    assert "missing key" in msg and "spring.preload_N" in msg and "[N]" in msg


def test_string_for_a_number(tmp_path, default):
    msg = load_error(modified(tmp_path, default, "spring.rate_N_per_m", "29770"))
    assert "spring.rate_N_per_m" in msg and "must be a number" in msg and "N/m" in msg


def test_list_of_two_for_a_vec3(tmp_path, default):
    msg = load_error(modified(tmp_path, default, "hardpoints.wheel_centre_m", [0.0, 0.75]))
    assert "hardpoints.wheel_centre_m" in msg and "list of 3 numbers" in msg and "[m]" in msg


@pytest.mark.parametrize("mass", [-2.72, 0.0])
def test_nonpositive_mass(tmp_path, default, mass):
    msg = load_error(modified(tmp_path, default, "parts.lower_arm.mass_kg", mass))
    assert "parts.lower_arm.mass_kg" in msg
    assert "allowed (0, 10000] kg" in msg


def test_negative_stiffness(tmp_path, default):
    msg = load_error(modified(tmp_path, default, "bushings.lower_arm_rear.translational_N_per_m",
                              [1e6, -2e6, 3.5e5]))
    assert "bushings.lower_arm_rear.translational_N_per_m" in msg
    assert "allowed [0, 1e+09] N/m" in msg


def test_negative_spring_rate(tmp_path, default):
    msg = load_error(modified(tmp_path, default, "spring.rate_N_per_m", -29770.0))
    assert "spring.rate_N_per_m" in msg and "allowed (0, 1e+09] N/m" in msg


def test_inertia_not_positive_definite(tmp_path, default):
    msg = load_error(modified(tmp_path, default, "parts.tie_rod.inertia_kgm2",
                              [0.0133, 0.0, 0.0133]))
    assert "parts.tie_rod.inertia_kgm2" in msg and "allowed (0, 10000] kg m^2" in msg


def test_inertia_not_positive_definite_multibody():
    """The multibody core rejects a tensor with a zero principal moment."""
    with pytest.raises(MultibodyError, match=r"body 'rod'.*positive definite.*> 0"):
        Body("rod", 1.0, np.diag([1e-2, 0.0, 1e-2]), np.zeros(3))


def test_coincident_joint_points(tmp_path, default):
    path = modified(tmp_path, default, "hardpoints.tie_rod_inner_m",
                    default["hardpoints"]["tie_rod_outer_m"])
    msg = load_error(path)
    assert "hardpoints.tie_rod_inner_m" in msg and "hardpoints.tie_rod_outer_m" in msg
    assert "coincide" in msg and ">= 1 mm" in msg


def test_left_point_on_the_mid_plane(tmp_path, default):
    path = modified(tmp_path, default, "hardpoints.tie_rod_inner_m", [-0.2, 0.0, -0.05])
    msg = load_error(path)
    assert "hardpoints.tie_rod_inner_m" in msg and "y > 1 mm" in msg


def _zero_bushings(vehicle, names):
    v = copy.deepcopy(vehicle)
    for b in names:
        v["bushings"][b]["translational_N_per_m"] = [0.0, 0.0, 0.0]
        v["bushings"][b]["rotational_Nm_per_rad"] = [0.0, 0.0, 0.0]
    return v


@pytest.mark.parametrize("condition", ["standing", "rolling", "spmd"])
def test_unconstrained_body(default, condition):
    """Zero A and G bush rates leave the lower arms free to spin about their
    ball joints: the error names the lower arm."""
    v = _zero_bushings(default, ["lower_arm_front", "lower_arm_rear"])
    with pytest.raises(VehicleError, match=r"(unconstrained|not supported).*lower_arm_(left|right)"):
        build_suspension(v, condition)


def test_subframe_without_mounts(default):
    """Rolling, without its four mounts the subframe hangs on the lower arms
    held only by the destabilizing strut preload: the error names it."""
    v = _zero_bushings(default, ["subframe_front", "subframe_rear"])
    with pytest.raises(VehicleError, match="subframe"):
        build_suspension(v, "rolling")


def test_subframe_without_mounts_standing_is_unstable(default):
    """Standing, the tires still hold the axle, but the steer mechanism then
    has negative stiffness from the strut preload: reported, not hidden."""
    v = _zero_bushings(default, ["subframe_front", "subframe_rear"])
    with pytest.raises(VehicleError, match=r"negative stiffness.*bushings or joints"):
        build_suspension(v, "standing")


def test_degenerate_tie_rod_geometry(default):
    """A vertical tie rod leaves the inner universal joint without a cross axis."""
    v = copy.deepcopy(default)
    outer = v["hardpoints"]["tie_rod_outer_m"]
    v["hardpoints"]["tie_rod_inner_m"] = [outer[0], outer[1], outer[2] - 0.3]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no division by zero on the way
        with pytest.raises(VehicleError, match=r"hardpoints\.tie_rod_inner_m.*vertical"):
            build_suspension(v, "standing")


def test_singular_constraint_jacobian():
    """Redundant joints (two spherical joints at one point) are reported
    with the body involved."""
    mdl = Model()
    mdl.add_body(Body("link", 1.0, np.eye(3) * 0.01, np.zeros(3)))
    p = np.array([0.1, 0.0, 0.0])
    mdl.add_joint(Spherical("pin_a", mdl.marker("link", p), mdl.marker(None, p)))
    mdl.add_joint(Spherical("pin_b", mdl.marker("link", p), mdl.marker(None, p)))
    mdl.finalize()
    with pytest.raises(MultibodyError, match=r"singular.*link"):
        mdl.check_topology()


def test_condition_is_checked(default):
    with pytest.raises(VehicleError, match="allowed standing, rolling, spmd"):
        build_suspension(default, "flying")
