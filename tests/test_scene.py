"""Scene loading and validation (coupling.scene)."""

from __future__ import annotations

import copy
import dataclasses
import json
import math

import pytest
from golden import golden

from coupling import scene as sc
from coupling.scene import (
    BoxDomain,
    Dem,
    ElectricField,
    Fluid,
    Lattice,
    Material,
    Particle,
    Run,
    Scene,
    SceneError,
    bundled_scene,
    bundled_scene_names,
    bundled_scene_text,
    load_scene,
    scene_from_dict,
    scene_from_toml,
)
from lbm import analytic


def default_dict() -> dict:
    return copy.deepcopy(bundled_scene().to_dict())


def problems_of(d: dict) -> list[tuple[str, str]]:
    with pytest.raises(SceneError) as info:
        scene_from_dict(d)
    return info.value.problems


def paths_of(d: dict) -> list[str]:
    return [path for path, _ in problems_of(d)]


def assert_mentions(d: dict, expected: list[tuple[str, str]]) -> None:
    """For each ``(path, words)``: the scene ``d`` has a problem at ``path`` saying ``words``."""
    problems = dict(problems_of(d))
    for path, words in expected:
        assert words in problems[path], (path, problems.get(path))


def test_scene_error_is_value_error():
    assert issubclass(SceneError, ValueError)


# --------------------------------------------------------------------------- default scene


def test_default_scene_is_bundled_and_valid():
    assert "default" in bundled_scene_names()
    s = bundled_scene("default")
    assert isinstance(s.domain, BoxDomain)
    assert len(s.particles) == 1
    p = s.particles[0]
    assert p.charge_c == 1e-15
    assert s.electric is not None
    assert s.electric.frequency_hz == 50.0
    assert math.hypot(*s.electric.amplitude_n_c) == 1e9
    # particle at the centre of a closed cube
    size = s.domain.size_m
    assert size[0] == size[1] == size[2]
    assert p.position_m == tuple(0.5 * x for x in size)
    d = s.derived
    assert d.duration_s == pytest.approx(5 / 50.0, rel=1e-12)


def test_default_scene_is_physically_meaningful_and_cheap():
    s = bundled_scene()
    d = s.derived
    p = s.particles[0]
    assert s.lattice is not None
    nu = s.fluid.kinematic_viscosity_m2_s
    omega = 2 * math.pi * s.electric.frequency_hz
    delta = math.sqrt(2 * nu / omega)
    # delta for water at 50 Hz ~ 80 um (task statement); 0.5 % covers the rounding of 80
    assert delta == pytest.approx(79.8e-6, rel=5e-3)
    box = s.domain.size_m[0]
    assert box / p.diameter_m >= 4.0          # "several particle diameters"
    assert box / delta >= 20.0                # ">> the viscous penetration depth"
    # Eq. 8 and stability
    assert d.tau == pytest.approx(0.5 + 3 * nu * d.lbm_dt_s / s.lattice.dx_m ** 2, rel=1e-12)
    assert 0.5 < d.tau < 1.0
    # cheap: 32^3..48^3 nodes and a few thousand steps (2-minute budget on 2 cores)
    assert all(32 <= n <= 48 for n in d.nodes)
    assert 1000 <= d.n_steps <= 5000
    # the speed estimate is the oscillating-sphere amplitude of validation.md section 2
    ref = analytic.oscillating_sphere_response(
        abs(p.charge_c) * 1e9, omega, 0.5 * p.diameter_m, p.density_kg_m3,
        s.fluid.density_kg_m3, s.fluid.viscosity_pa_s)
    # same closed-form expression evaluated twice: agreement to rounding
    assert d.particle_speed_estimate_m_s == pytest.approx(ref.velocity_amplitude_m_s, rel=1e-12)
    assert ref.displacement_amplitude_m < 0.25 * 0.5 * p.diameter_m   # |X| << a (roughly)
    assert d.mach_estimate == pytest.approx(
        ref.velocity_amplitude_m_s * d.lbm_dt_s / s.lattice.dx_m * math.sqrt(3), rel=1e-12)
    assert d.mach_estimate < s.lattice.mach_limit
    # DEM step: integer substeps, a small fraction of the Rayleigh time
    assert d.dem_dt_s * d.dem_substeps == pytest.approx(d.lbm_dt_s, rel=1e-12)
    mat = s.materials[p.material]
    t_r = analytic.rayleigh_time_step(0.5 * p.diameter_m, p.density_kg_m3,
                                      mat.youngs_modulus_pa, mat.poisson_ratio)
    assert d.dem_dt_s <= 0.2 * t_r


# --------------------------------------------------------------------------- round trips


def test_round_trip_dict_json_and_file(tmp_path):
    s = bundled_scene()
    d = s.to_dict()
    assert scene_from_dict(d) == s
    assert scene_from_dict(json.loads(json.dumps(d))) == s
    path = tmp_path / "scene.toml"
    path.write_text(bundled_scene_text("default"))
    assert load_scene(path) == s


def test_replace_revalidates_and_scenes_hash():
    s = bundled_scene()
    shorter = dataclasses.replace(s, run=Run(seconds=0.01))
    assert shorter.derived.n_steps == 100
    assert hash(shorter) != hash(s) and hash(bundled_scene()) == hash(s)
    assert len({s, bundled_scene(), shorter}) == 2
    with pytest.raises(SceneError, match="run.cycles"):
        dataclasses.replace(s, electric=None)   # cycles now count a missing field


def test_dataclasses_built_directly_equal_the_toml_scene():
    toml = bundled_scene()
    direct = Scene(
        description=toml.description,
        domain=BoxDomain(size_m=(2.4e-3, 2.4e-3, 2.4e-3), wall_material="quartz"),
        fluid=Fluid(density_kg_m3=1000.0, viscosity_pa_s=1e-3),
        lattice=Lattice(dx_m=5e-5, dt_s=1e-4),
        particles=(Particle(position_m=(1.2e-3, 1.2e-3, 1.2e-3), diameter_m=5e-4,
                            density_kg_m3=2650, material="quartz", charge_c=1e-15),),
        materials={"quartz": Material(youngs_modulus_pa=1e9, poisson_ratio=0.17,
                                      restitution=0.9, friction=0.5)},
        dem=Dem(substeps=400, em_interval=400),
        electric=ElectricField(amplitude_n_c=(1e9, 0, 0), frequency_hz=50),
        run=Run(cycles=5),
        output=sc.Output(particles_interval=5, fields_interval=200),
    )
    assert direct == toml
    assert isinstance(direct.particles[0].density_kg_m3, float)   # ints normalised


def test_directly_built_scene_keeps_the_liggghts_material_limits():
    """A Material takes E = 1e6 Pa and nu = -0.1; a scene (LIGGGHTS) does not."""
    soft = Material(youngs_modulus_pa=1e6, poisson_ratio=-0.1, restitution=0.9, friction=0.5)
    with pytest.raises(SceneError) as info:
        dataclasses.replace(bundled_scene(), materials={"quartz": soft})
    assert [path for path, _ in info.value.problems] == [
        "materials.quartz.youngs_modulus_pa", "materials.quartz.poisson_ratio"]
    named = Material(name="quartz", density_kg_m3=2650.0, youngs_modulus_pa=1e9,
                     poisson_ratio=0.17, restitution=0.9, friction=0.5)
    s = dataclasses.replace(bundled_scene(), materials={"quartz": named})
    assert s.to_dict()["materials"] == bundled_scene().to_dict()["materials"]


def test_tau_given_derives_dt_by_eq8():
    d = default_dict()
    del d["lattice"]["dt_s"]
    d["lattice"]["tau"] = 0.58
    d["dem"] = {"substeps": 400}
    s = scene_from_dict(d)
    nu = 1e-6
    assert s.derived.tau == 0.58
    assert s.derived.lbm_dt_s == pytest.approx((0.58 - 0.5) * (5e-5) ** 2 / (3 * nu), rel=1e-12)
    assert scene_from_dict(s.to_dict()) == s


def test_dem_only_scene():
    d = default_dict()
    d["fluid"] = {"enabled": False}
    del d["lattice"]
    d["dem"] = {"dt_s": 2e-7}
    d["output"]["fields_interval"] = 0
    s = scene_from_dict(d)
    assert s.lattice is None
    assert s.derived.lbm_dt_s is None and s.derived.nodes is None
    assert s.derived.step_dt_s == 2e-7
    assert s.derived.dem_substeps == 1
    assert s.derived.n_steps == round(0.1 / 2e-7)
    assert scene_from_dict(s.to_dict()) == s


def fracture_dict() -> dict:
    d = default_dict()
    d["domain"] = {"kind": "fracture", "length_x_m": 2.4e-3, "length_y_m": 2.4e-3,
                   "aperture_m": 1.6e-3, "roughness_amplitude_m": 1e-4,
                   "correlation_length_m": 6e-4, "seed": 3, "wall_material": "quartz"}
    del d["particles"]
    d["packing"] = {"solid_fraction": 0.1, "diameter_m": 3e-4, "density_kg_m3": 2650.0,
                    "charge_c": 1e-15, "material": "quartz", "seed": 1}
    d["body_force"] = {"acceleration_m_s2": [0.5, 0.0, 0.0]}
    d["lattice"]["dt_s"] = 2.5e-5  # the smaller particle moves faster: start-up Mach < 0.1
    # charged pairs in x, y periodic: the minimum image needs a cutoff <= half of 2.4 mm
    d["coulomb"]["cutoff_m"] = 1.0e-3
    return d


def test_fracture_scene_with_packing():
    s = scene_from_dict(fracture_dict())
    assert s.domain.periodic == (True, True, False)
    # FractureGeometry's convention: RMS roughness, lower mean plane z = 0; the bounding
    # box spans the generated walls and the lattice adds one solid layer each side
    g = s.domain.geometry
    z0 = float(g.lower_z_m.min())
    assert s.domain.origin_m == (0.0, 0.0, z0)
    assert s.domain.extent_m == (2.4e-3, 2.4e-3, float(g.upper_z_m.max()) - z0)
    nz = math.ceil((float(g.upper_z_m.max()) - (z0 - 5e-5)) / 5e-5 - 1e-12) + 1
    assert s.derived.nodes == (48, 48, nz)
    assert s.domain.wall_names == ("lower", "upper")
    assert scene_from_dict(s.to_dict()) == s


def test_bundled_scenes_all_load():
    for name in bundled_scene_names():
        assert isinstance(bundled_scene(name), Scene)


def test_unknown_bundled_scene():
    with pytest.raises(ValueError, match="unknown bundled scene 'nope'.*default"):
        bundled_scene("nope")


# --------------------------------------------------------------------------- invalid input


def test_unknown_key_names_the_allowed_keys_and_suggests():
    d = default_dict()
    d["lattice"]["tua"] = 0.6
    [(path, msg)] = problems_of(d)
    assert path == "lattice.tua"
    assert "did you mean 'tau'" in msg and "dx_m" in msg and "dt_s" in msg


def test_unknown_top_level_section():
    d = default_dict()
    d["partcles"] = []
    [(path, msg)] = problems_of(d)
    assert path == "partcles" and "did you mean 'particles'" in msg


def test_missing_required_keys_and_sections():
    d = default_dict()
    del d["particles"][0]["diameter_m"]
    del d["run"]
    problems = dict(problems_of(d))
    assert problems["particles[0].diameter_m"] == "missing (required)"
    assert problems["run"] == "missing (required section)"


def test_wrong_types():
    d = default_dict()
    d["particles"][0]["diameter_m"] = "0.5 mm"
    d["dem"]["substeps"] = 2.5
    d["output"]["vtk"] = "yes"
    d["fields"]["electric"]["amplitude_n_c"] = [1e9, 0]
    d["particles"][0]["charge_c"] = True
    assert_mentions(d, [
        ("particles[0].diameter_m", "must be a number, got '0.5 mm' (str)"),
        ("dem.substeps", "must be an integer, got 2.5 (float)"),
        ("output.vtk", "must be true or false"),
        ("fields.electric.amplitude_n_c", "vector of 3 numbers"),
        ("particles[0].charge_c", "must be a number, got True (bool)"),
    ])


def test_out_of_range_values():
    d = default_dict()
    d["particles"][0]["diameter_m"] = -0.001
    d["materials"]["quartz"]["poisson_ratio"] = 0.5
    d["materials"]["quartz"]["restitution"] = 0.0
    d["fluid"]["viscosity_pa_s"] = 0
    problems = dict(problems_of(d))
    assert problems["particles[0].diameter_m"] == "must be > 0, got -0.001"
    assert "must be < 0.5" in problems["materials.quartz.poisson_ratio"]
    assert "must be > 0" in problems["materials.quartz.restitution"]
    assert "must be > 0" in problems["fluid.viscosity_pa_s"]


def test_negative_poisson_ratio_liggghts_would_refuse():
    """LIGGGHTS 3.8 ends the process on "0 <= poissonsRatio <= 0.5 required" (measured with
    the standalone binary): the scene refuses what the material type alone would take."""
    d = default_dict()
    d["materials"]["quartz"]["poisson_ratio"] = -0.2
    [(path, msg)] = problems_of(d)
    assert path == "materials.quartz.poisson_ratio"
    assert msg.startswith("must be >= 0 (LIGGGHTS") and msg.endswith("got -0.2")
    d["materials"]["quartz"]["poisson_ratio"] = 0.0
    assert scene_from_dict(d).materials["quartz"].poisson_ratio == 0.0


def test_tau_at_or_below_half():
    d = default_dict()
    del d["lattice"]["dt_s"]
    d["lattice"]["tau"] = 0.5
    [(path, msg)] = problems_of(d)
    assert path == "lattice.tau" and "must be > 1/2" in msg and "0.5" in msg


def test_tau_and_dt_both_or_neither():
    d = default_dict()
    d["lattice"]["tau"] = 0.6
    assert paths_of(d) == ["lattice.tau"]
    del d["lattice"]["tau"], d["lattice"]["dt_s"]
    [(path, msg)] = problems_of(d)
    assert path == "lattice.tau" and "neither" in msg


def test_unknown_option_strings():
    d = default_dict()
    d["lattice"]["precision"] = "float16"
    d["lattice"]["solid_operator"] = "bb"
    d["domain"]["kind"] = "sphere"
    assert_mentions(d, [
        ("lattice.precision", "unknown option 'float16'"),
        ("lattice.precision", "'float32'"),
        ("lattice.solid_operator", "'nbb', 'sp', 'hbb'"),
        ("domain.kind", "'box', 'fracture'"),
    ])


def test_cycles_with_zero_frequency():
    d = default_dict()
    d["fields"]["electric"]["frequency_hz"] = 0.0
    d["particles"][0]["charge_c"] = 0.0   # keep the (static-field) Mach estimate out of it
    [(path, msg)] = problems_of(d)
    assert path == "run.cycles" and "frequency_hz > 0" in msg and "run.seconds" in msg


def test_cycles_and_seconds_together():
    d = default_dict()
    d["run"]["seconds"] = 0.1
    [(path, msg)] = problems_of(d)
    assert path == "run.cycles" and "exactly one" in msg


def test_particle_outside_domain_and_overlap():
    d = default_dict()
    p0 = d["particles"][0]
    d["particles"].append({**p0, "position_m": [1.2e-3, 1.2e-3, 2.3e-3]})   # pokes out in z
    d["particles"].append({**p0, "position_m": [1.5e-3, 1.2e-3, 1.2e-3]})   # overlaps p0
    problems = problems_of(d)
    msgs = dict(problems)
    assert "outside the domain" in msgs["particles[1].position_m"]
    assert "z = 0.0023" in msgs["particles[1].position_m"]
    assert "overlaps particles[0]" in msgs["particles[2].position_m"]


def test_unknown_material_reference():
    d = default_dict()
    d["particles"][0]["material"] = "steel"
    d["domain"]["wall_material"] = "granite"
    msgs = dict(problems_of(d))
    assert "unknown material 'steel'" in msgs["particles[0].material"]
    assert "quartz" in msgs["particles[0].material"]
    assert "unknown material 'granite'" in msgs["domain.wall_material"]


def test_domain_not_whole_number_of_spacings():
    d = default_dict()
    d["lattice"]["dx_m"] = 7e-5
    d["dem"]["substeps"] = 4000   # keep the Rayleigh check satisfied
    d["dem"]["em_interval"] = 4000
    paths = paths_of(d)
    assert paths.count("lattice.dx_m") == 3


def test_dem_step_must_divide_the_lbm_step():
    d = default_dict()
    d["dem"] = {"dt_s": 3e-7}
    msgs = dict(problems_of(d))
    assert "whole number" in msgs["dem.dt_s"]


def test_dem_step_against_rayleigh_time():
    d = default_dict()
    d["dem"] = {"substeps": 2}
    msgs = dict(problems_of(d))
    assert "Rayleigh time" in msgs["dem.substeps"]


def test_em_interval_must_align_with_substeps():
    d = default_dict()
    d["dem"]["em_interval"] = 30
    msgs = dict(problems_of(d))
    assert "divide dem substeps N = 400" in msgs["dem.em_interval"]


def test_mach_estimate_over_limit():
    d = default_dict()
    d["particles"][0]["charge_c"] = 1e-12   # 1e-3 N: the paper's unstable case
    msgs = dict(problems_of(d))
    assert "Mach number" in msgs["lattice.mach_limit"]


def test_lattice_and_fluid_consistency():
    d = default_dict()
    d["fluid"] = {"enabled": False, "density_kg_m3": 1000.0}
    msgs = dict(problems_of(d))
    assert "not allowed when enabled = false" in msgs["fluid.density_kg_m3"]
    d["fluid"] = {"enabled": False}
    msgs = dict(problems_of(d))
    assert "not allowed when fluid.enabled = false" in msgs["lattice"]
    assert "dem.substeps" in msgs and "dem.dt_s" in msgs
    assert "output.fields_interval" in msgs


def test_fracture_walls_must_not_touch():
    d = fracture_dict()
    d["domain"]["roughness_amplitude_m"] = 0.9e-3
    msgs = dict(problems_of(d))
    assert "walls never touch" in msgs["domain.aperture_m"]


def test_packing_needs_fraction_or_state():
    d = fracture_dict()
    d["packing"]["state_path"] = "pack.npz"
    msgs = dict(problems_of(d))
    assert "not allowed with state_path" in msgs["packing.solid_fraction"]
    d["particles"] = default_dict()["particles"]
    del d["packing"]["state_path"]
    msgs = dict(problems_of(d))
    assert "not both" in msgs["packing"]


def test_invalid_toml_text():
    with pytest.raises(SceneError, match="not valid TOML"):
        scene_from_toml("[domain\nkind = 'box'", source="broken.toml")


def test_every_problem_is_reported_together():
    d = default_dict()
    d["lattice"]["tua"] = 0.6                       # unknown key
    d["lattice"]["mach_limit"] = -1                 # range
    d["particles"][0]["diameter_m"] = -0.001        # range
    d["particles"].append({"position_m": [0, 0, 0]})  # three missing keys
    d["materials"]["quartz"]["friction"] = "high"   # type
    d["run"] = {"cycles": 5, "seconds": 1}          # exclusive keys
    d["output"]["particles_interval"] = 0           # range
    err = pytest.raises(SceneError, scene_from_dict, d).value
    paths = [path for path, _ in err.problems]
    assert sorted(paths) == sorted([
        "lattice.tua", "lattice.mach_limit", "particles[0].diameter_m",
        "particles[1].diameter_m", "particles[1].density_kg_m3", "particles[1].material",
        "materials.quartz.friction", "run.cycles", "output.particles_interval"])
    text = str(err)
    assert text.startswith("9 problems")
    assert "particles[0].diameter_m: must be > 0, got -0.001" in text


def test_cross_checks_are_reported_together():
    d = default_dict()
    d["particles"][0]["material"] = "steel"
    d["particles"][0]["position_m"] = [0.0, 1.2e-3, 1.2e-3]
    d["fields"]["electric"]["frequency_hz"] = 0.0
    d["dem"]["em_interval"] = 30
    paths = paths_of(d)
    for expected in ("particles[0].material", "particles[0].position_m", "run.cycles",
                     "dem.em_interval"):
        assert expected in paths


def test_direct_dataclass_errors():
    with pytest.raises(SceneError, match="diameter_m: must be > 0"):
        Particle(position_m=(0, 0, 0), diameter_m=0.0, density_kg_m3=1.0, material="m")
    with pytest.raises(SceneError, match="must be a Lattice"):
        Scene(domain=BoxDomain(size_m=(1, 1, 1)), fluid=Fluid(density_kg_m3=1.0,
              viscosity_pa_s=1.0), run=Run(seconds=1.0), lattice="fine")  # type: ignore[arg-type]


def test_neighbor_skin_follows_the_speed_estimate():
    # fracture_35: 0.0996 m/s, dt_DEM 6.25e-8 s -> 2 v dt 100 = 1.25 um, below the floor
    # d / 20 = 5 um of the d = 0.1 mm spheres.  Tolerances: the skins are one or three
    # float products (rel 1e-15 / 1e-12 is round-off only); the speed estimate is the
    # stored one (tests/regression/golden_values.json, closed form: rel 1e-12).
    d = sc.bundled_scene("fracture_35").derived
    speed, dt = d.particle_speed_estimate_m_s, d.dem_dt_s
    assert speed == pytest.approx(golden("scene.fracture_35.particle_speed_estimate_m_s"),
                                  rel=1e-12) and dt == 6.25e-8
    assert sc.neighbor_skin_m(1e-4, speed, dt) == pytest.approx(0.05 * 1e-4, rel=1e-15)
    # 2 * 1 m/s * 6.25e-8 s * 100 = 12.5 um, between the bounds
    assert sc.neighbor_skin_m(1e-4, 1.0, dt) == pytest.approx(1.25e-5, rel=1e-12)
    assert sc.neighbor_skin_m(1e-4, 1e3, dt) == pytest.approx(0.25e-4, rel=1e-15)
    for speed in (0.0, math.inf):  # no usable estimate: the largest skin
        assert sc.neighbor_skin_m(1e-4, speed, dt) == pytest.approx(0.25e-4, rel=1e-15)
    assert sc.neighbor_skin_m(1e-4, 1.0, None) == pytest.approx(0.25e-4, rel=1e-15)
