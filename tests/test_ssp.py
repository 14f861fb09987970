"""SSP 1.0 export / import / validation of systems (orchestrator.cosim.ssp), the
`shimmy export-ssp` and `shimmy validate` commands, and libcosim running the
exported archive unchanged."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from orchestrator.cosim.ssp import (
    NS,
    SspError,
    model_variables,
    read_document,
    read_system,
    validate_file,
    validate_system,
    write_ssd,
    write_ssp,
)
from orchestrator.cosim.system import Connection, Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

ROOT = Path(__file__).resolve().parent.parent
MODELS = ("Suspension", "Tire", "Road", "Steering")


@pytest.fixture(scope="module")
def fmus(fmu_paths):
    return {m: str(Path(fmu_paths[m]).resolve()) for m in MODELS}


@pytest.fixture(scope="module")
def vehicle():
    from fmus.suspension.vehicle import load_vehicle

    return load_vehicle(None)


@pytest.fixture
def system(fmus, vehicle):
    """The shipped system at 72 km/h with one value of each parameter type."""
    case = case_parameters(speed_kmh=72.0, road_class="C", unbalance_g=25.0, seed=7)
    # Boolean (not the default, which the system would not bind)
    case["suspension"]["steering.rack_behind_axle"] = False
    return shimmy_system(fmus, vehicle, case, Experiment(0.0, 2.0, 5e-4))


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmus, vehicle):
    case = case_parameters(speed_kmh=72.0, road_class="C", unbalance_g=25.0, seed=7)
    s = shimmy_system(fmus, vehicle, case, Experiment(0.0, 2.0, 5e-4))
    path = tmp_path_factory.mktemp("ssp") / "shimmy.ssp"
    write_ssp(s, path)
    return path


# ------------------------------------------------------------------ round trip

def test_no_pythonfmu_import():
    code = "import sys, orchestrator.cosim.ssp; assert 'pythonfmu' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def _types(system):
    return {(c.name, k): type(v) for c in system.components for k, v in c.parameters.items()}


def test_ssd_round_trip_is_equal(system, tmp_path):
    system.component("tire_right").step_ratio = 2  # osp:StepSizeHint
    path = write_ssd(system, tmp_path / "x.ssd")
    back = read_system(path)
    assert back == system
    assert _types(back) == _types(system)
    t = _types(back)
    assert t[("road", "seed")] is int and t[("road", "road_class")] is str
    assert t[("road", "speed")] is float and t[("suspension", "steering.rack_behind_axle")] is bool
    assert back.experiment == Experiment(0.0, 2.0, 5e-4)
    # FMU sources are written relative to the .ssd's folder
    root = ET.parse(path).getroot()
    srcs = [c.get("source") for c in root.iter(f"{{{NS['ssd']}}}Component")]
    assert all(not os.path.isabs(s) for s in srcs)


def test_ssp_round_trip_is_self_contained(system, tmp_path):
    path = write_ssp(system, tmp_path / "x.ssp")
    with zipfile.ZipFile(path) as z:
        names = sorted(z.namelist())
    assert names == ["SystemStructure.ssd"] + sorted(f"resources/{m}.fmu" for m in MODELS)
    back = read_system(path, extract_dir=tmp_path / "extract")
    for a, b in zip(back.components, system.components):
        assert Path(a.source).is_absolute() and Path(a.source).parent.name == "resources"
        assert Path(a.source).read_bytes() == Path(b.source).read_bytes()
        a.source = b.source
    assert back == system
    assert _types(back) == _types(system)
    assert back.component("tire_left").source == back.component("tire_right").source
    assert not list(tmp_path.glob(".x.ssp.*"))  # the temporary file is gone


def test_parameter_binding_from_external_ssv(fmus, tmp_path):
    ssv = tmp_path / "road.ssv"
    ssv.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="{NS['ssv']}" version="1.0" name="road">
  <ssv:Parameters>
    <ssv:Parameter name="seed"><ssv:Integer value="3"/></ssv:Parameter>
    <ssv:Parameter name="road_class"><ssv:String value="E"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
""")
    s = shimmy_system(fmus, None, {}, Experiment(0.0, 1.0, 1e-3))
    write_ssd(s, tmp_path / "x.ssd")
    tree = ET.parse(tmp_path / "x.ssd")
    road = next(c for c in tree.getroot().iter(f"{{{NS['ssd']}}}Component")
                if c.get("name") == "road")
    pb = ET.SubElement(road, f"{{{NS['ssd']}}}ParameterBindings")
    ET.SubElement(pb, f"{{{NS['ssd']}}}ParameterBinding", {"source": "road.ssv"})
    tree.write(tmp_path / "x.ssd")
    back = read_system(tmp_path / "x.ssd")
    assert back.component("road").parameters == {"seed": 3, "road_class": "E"}
    assert validate_file(tmp_path / "x.ssd") == []


# ------------------------------------------------------------------ validation

def test_shipped_system_validates(system, exported, tmp_path):
    assert validate_system(system) == []
    assert validate_file(exported, extract_dir=tmp_path) == []


def _only(problems, *words):
    """The single problem that mentions every word."""
    hits = [p for p in problems if all(w in p for w in words)]
    assert len(hits) == 1, problems
    return hits[0]


def test_unknown_variable(system):
    system.connections[0] = Connection("road", "z_middle", "tire_left", "z_road")
    system.component("tire_left").parameters["stiffnes"] = 1.0
    p = validate_system(system)
    _only(p, "connection road.z_middle -> tire_left.z_road", "unknown variable road.z_middle")
    _only(p, "parameter binding tire_left.stiffnes", "unknown variable")
    assert len(p) == 2, p


def test_causality_mismatch(system):
    system.connections.append(Connection("suspension", "x_left", "tire_left", "Fx"))
    system.component("steering").parameters["column_torque"] = 1.0  # an output
    p = validate_system(system)
    _only(p, "suspension.x_left -> tire_left.Fx", "causality mismatch",
          "end tire_left.Fx is 'output'")
    _only(p, "parameter binding steering.column_torque", "causality mismatch")
    assert len(p) == 2, p


def test_type_mismatch(system):
    system.connections.append(Connection("tire_left", "Fx", "road", "road_class"))
    system.component("road").parameters["seed"] = "seven"
    p = validate_system(system)
    _only(p, "tire_left.Fx -> road.road_class", "type mismatch",
          "Real tire_left.Fx -> String road.road_class")
    # road_class is a parameter, not an input: reported as well
    _only(p, "tire_left.Fx -> road.road_class", "causality mismatch", "end road.road_class")
    _only(p, "parameter binding road.seed", "type mismatch", "String value for Integer variable")
    assert len(p) == 3, p


def _tire_without_starts(src, dst, names):
    """A copy of the Tire FMU whose inputs ``names`` have no start value
    (every input of the shipped FMUs has one, as FMI 2.0 requires of inputs)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info.filename)
            if info.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                for sv in root.iter("ScalarVariable"):
                    if sv.get("name") in names:
                        assert sv.get("causality") == "input"
                        for child in sv:
                            child.attrib.pop("start", None)
                data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
            zout.writestr(info, data)
    return dst


def test_unconnected_input_without_start(system, tmp_path):
    tire = _tire_without_starts(system.component("tire_left").source,
                                tmp_path / "Tire.fmu", {"Fx_ext", "z_road"})
    assert model_variables(tire)["Fx_ext"].start is None
    system.component("tire_left").source = str(tire)
    p = validate_system(system)
    # Fx_ext is not connected in the shipped system; z_road is connected.
    assert p == ["input tire_left.Fx_ext: not connected and has no start value"]
    system.component("tire_left").parameters["Fx_ext"] = 0.0  # a binding gives it a start
    assert validate_system(system) == []


def test_duplicate_connection(system):
    first = system.connections[0]
    system.connections.append(first)
    system.connections.append(Connection("road", "z_right", first.end, first.end_var))
    p = validate_system(system)
    _only(p, f"connection {first}", "duplicate connection")
    _only(p, f"connection road.z_right -> {first.end}.{first.end_var}",
          f"already connected to {first.start}.{first.start_var}")
    assert len(p) == 2, p


def test_missing_fmu(system, tmp_path):
    system.component("steering").source = str(tmp_path / "gone" / "Steering.fmu")
    p = validate_system(system)
    # reported once, not once per connection or binding of the component
    assert p == [f"component 'steering': FMU not found: {tmp_path / 'gone' / 'Steering.fmu'}"]
    system.connections.append(Connection("wheel", "x", "steering", "column_angle"))
    _only(validate_system(system), "connection wheel.x -> steering.column_angle",
          "unknown element 'wheel'")
    with pytest.raises(SspError, match="steering.*FMU not found"):
        write_ssp(system, tmp_path / "x.ssp")


def test_declared_connectors_are_checked(system, tmp_path):
    path = write_ssd(system, tmp_path / "x.ssd")
    text = path.read_text()
    # steering.column_angle declared as an Integer output; tire_left.F_unb_z undeclared
    text = text.replace(
        '<ssd:Connector name="column_angle" kind="input">\n            <ssc:Real />',
        '<ssd:Connector name="column_angle" kind="output">\n            <ssc:Integer />')
    assert "ssc:Integer" in text
    path.write_text(text)
    doc = read_document(path)
    doc.system.connections.append(Connection("tire_left", "F_unb_z", "tire_right", "Fx_ext"))
    doc.connectors.pop(("tire_left", "F_unb_z"))
    p = validate_system(doc.system, doc.connectors, doc.binding_types)
    _only(p, "connector steering.column_angle", "causality mismatch", "'output'")
    _only(p, "connector steering.column_angle", "type mismatch", "declared Integer")
    _only(p, "tire_left.F_unb_z -> tire_right.Fx_ext", "tire_left.F_unb_z is not declared")
    assert len(p) == 3, p


@pytest.mark.parametrize("content, match", [
    (b"PK\x03\x04 garbled", "not a valid .ssp"),
    (b"not a zip at all", "not a valid .ssp"),
])
def test_unreadable_ssp(tmp_path, content, match):
    (tmp_path / "bad.ssp").write_bytes(content)
    with pytest.raises(SspError, match=match):
        read_system(tmp_path / "bad.ssp", extract_dir=tmp_path / "x")


def test_unreadable_ssd(tmp_path):
    (tmp_path / "a.ssd").write_text("<ssd:SystemStructureDescription")
    with pytest.raises(SspError, match="not a valid SSD XML"):
        read_system(tmp_path / "a.ssd")
    (tmp_path / "b.ssd").write_text("<SystemStructureDescription/>")
    with pytest.raises(SspError, match="not ssd:SystemStructureDescription"):
        read_system(tmp_path / "b.ssd")
    with zipfile.ZipFile(tmp_path / "c.ssp", "w") as z:
        z.writestr("other.txt", "x")
    with pytest.raises(SspError, match="no SystemStructure.ssd"):
        read_system(tmp_path / "c.ssp", extract_dir=tmp_path / "x")


# -------------------------------------------------------------------- libcosim

def test_libcosim_runs_exported_ssp(exported):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(exported))  # step from the osp annotation
    assert ex.num_slaves() == 5
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(1)
    assert ex.status().current_time == 500_000  # 5e-4 s, the exported step [ns]
    assert ex.simulate_until(target_time=100_000_000)  # 0.1 s
    road = ex.slave_index_from_instance_name("road")
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(road)}
    # the SSP's bindings reached the FMU (shipped start values: 33.3 m/s, seed 0, class D)
    speed, distance = obs.last_real_values(road, [vr["speed"], vr["distance"]])
    assert speed == pytest.approx(20.0, rel=1e-12)
    assert distance == pytest.approx(20.0 * 0.1, rel=1e-9)
    assert obs.last_integer_values(road, [vr["seed"]]) == [7]
    assert obs.last_string_values(road, [vr["road_class"]]) == [b"C"]
    tire = ex.slave_index_from_instance_name("tire_left")
    tvr = {v.name.decode(): v.reference for v in ex.slave_variables(tire)}
    assert obs.last_real_values(tire, [tvr["unbalance_mass_left"]]) == [pytest.approx(25.0)]
    assert obs.last_integer_values(tire, [tvr["side"]]) == [1]
    steer = ex.slave_index_from_instance_name("steering")
    svr = {v.name.decode(): v.reference for v in ex.slave_variables(steer)}
    torque, = obs.last_real_values(steer, [svr["steering_torque"]])
    assert torque == torque and abs(torque) < 1e9  # finite


# ------------------------------------------------------------------------- CLI

def _shimmy(*args, cache):
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(cache))
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)


def test_cli_export_then_validate(fmus, tmp_path):
    out = tmp_path / "shimmy.ssp"
    fmu_dir = Path(fmus["Tire"]).parent
    r = _shimmy("export-ssp", out, "--fmu-dir", fmu_dir, "--speed-kmh", "90", "--step",
                "0.002", cache=tmp_path / "cache")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout
    r = _shimmy("validate", out, cache=tmp_path / "cache")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "valid" in r.stdout
    s = read_system(out, extract_dir=tmp_path / "x")
    assert s.experiment.step == 0.002
    assert s.component("road").parameters["speed"] == pytest.approx(25.0)
    # existing file without --force
    r = _shimmy("export-ssp", out, "--fmu-dir", fmu_dir, cache=tmp_path / "cache")
    assert r.returncode == 2 and "--force" in r.stderr and "Traceback" not in r.stderr


def test_cli_validate_reports_problems(system, tmp_path):
    system.connections.append(system.connections[0])
    path = write_ssd(system, tmp_path / "dup.ssd")
    r = _shimmy("validate", path, "--json", cache=tmp_path / "cache")
    assert r.returncode == 1, r.stderr
    import json
    doc = json.loads(r.stdout)
    assert doc["valid"] is False and len(doc["problems"]) == 1
    assert "duplicate connection" in doc["problems"][0]


@pytest.mark.parametrize("name, content", [("garbled.ssp", b"PK\x03\x04\x00garbage"),
                                           ("garbled.ssd", b"<ssd:System")])
def test_cli_validate_garbled_file(tmp_path, name, content):
    (tmp_path / name).write_bytes(content)
    r = _shimmy("validate", tmp_path / name, cache=tmp_path / "cache")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shimmy: error:") and name in lines[0]


def test_cli_export_bad_option(tmp_path):
    r = _shimmy("export-ssp", tmp_path / "x.ssp", "--step", "0", cache=tmp_path / "cache")
    assert r.returncode == 2 and "--step" in r.stderr and "Traceback" not in r.stderr
    r = _shimmy("export-ssp", tmp_path / "x.txt", "--fmu-dir", tmp_path,
                cache=tmp_path / "cache")
    assert r.returncode == 2 and "must end in .ssp" in r.stderr


def test_cli_validate_against_vehicle(exported, tmp_path):
    import re

    from fmus.suspension.vehicle import default_vehicle_path

    text = Path(default_vehicle_path()).read_text()
    m = re.search(r"^rack_damping_Ns_per_m = ([0-9.e+-]+)", text, re.M)
    assert m, "shipped data set has no steering rack damping"
    shipped = float(m.group(1))
    car = tmp_path / "car.toml"
    car.write_text(text.replace(m.group(0), "rack_damping_Ns_per_m = 6000.0"))
    r = _shimmy("validate", exported, "--vehicle", default_vehicle_path(), cache=tmp_path / "c")
    assert r.returncode == 0, r.stdout + r.stderr
    r = _shimmy("validate", exported, "--vehicle", car, cache=tmp_path / "c")
    assert r.returncode == 1, r.stdout + r.stderr
    assert r.stdout.splitlines()[0] == (
        f"parameter binding suspension.steering.rack_damping_Ns_per_m: bound to {shipped}, the "
        f"vehicle data set {car} says 6000.0")
