"""Model only what a scene requires: each solver part and force term is built
and computed only when the scene needs it, and the run summary says which were active and
how long each took.

The scenes are the small 2.4 mm box of ``tests/scene_fixtures.py`` (16^3 nodes, one
d = 0.6 mm sphere, 200 DEM substeps), run for a few steps.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scene_fixtures import DEM_ONLY_DT_S, SMALL_CHARGED_BOX, with_sections, without_fluid

from coupling.scene import SceneError, scene_from_dict

#: The shared small scene (tests/scene_fixtures.py), run for four LBM steps.
BASE: dict[str, Any] = {**SMALL_CHARGED_BOX, "run": {"seconds": 4 * 9e-4}}
EM_TERMS = {"lorentz_e", "lorentz_b", "coulomb", "biot_savart"}


def scene_dict(**changes: Any) -> dict[str, Any]:
    return with_sections(BASE, **changes)


def dem_only(**changes: Any) -> dict[str, Any]:
    """:func:`scene_dict` without fluid, run for 50 DEM steps."""
    d = without_fluid(scene_dict(**changes))
    d["run"] = {"seconds": 50 * DEM_ONLY_DT_S}
    return d


def two_particles(d: dict[str, Any], q: tuple[float, float]) -> dict[str, Any]:
    p0 = d["particles"][0]
    d["particles"] = [dict(p0, position_m=[0.75e-3, 1.2e-3, 1.2e-3], charge_c=q[0]),
                      dict(p0, position_m=[1.65e-3, 1.2e-3, 1.2e-3], charge_c=q[1])]
    return d


def run(d: dict[str, Any], out: Path):
    from coupling.driver import CoupledSimulation

    sim = CoupledSimulation(scene_from_dict(d), out, progress=False)
    try:
        return sim.run(), sim
    finally:
        sim.close()


def check_summary(summary, expected_parts: set[str]) -> None:
    """The summary lists exactly the active parts; timings cover the loop."""
    assert set(summary.active_parts) == expected_parts
    assert len(summary.active_parts) == len(set(summary.active_parts))
    t = summary.timings_s
    assert all(v >= 0.0 for v in t.values())
    # orchestration is defined as the rest of the loop, so the parts add up to the wall
    # time (up to float rounding of the subtraction)
    assert sum(t.values()) == pytest.approx(summary.wall_s, rel=1e-9)
    data = json.loads(Path(summary.outputs["summary"]).read_text())
    assert data["active_parts"] == summary.active_parts
    assert data["timings_s"] == pytest.approx(t)


def test_dem_only_scene_never_allocates_a_lattice_nor_imports_lbm(tmp_path):
    """In a fresh interpreter: after a DEM-only run, no lattice exists and no lbm module
    that allocates one (solver, imb, kernels) was ever imported."""
    code = textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_model_only_needed import dem_only
        from coupling.scene import scene_from_dict
        from coupling.driver import CoupledSimulation
        with CoupledSimulation(scene_from_dict(dem_only()), {str(tmp_path)!r},
                               progress=False) as sim:
            s = sim.run()
            out = dict(fluid=sim.fluid is None, imb=sim.imb is None,
                       parts=s.active_parts, timings=sorted(s.timings_s),
                       lbm=sorted(m for m in sys.modules if m.startswith("lbm")))
        print("RESULT" + json.dumps(out))
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")][-1]
    res = json.loads(line[len("RESULT"):])
    assert res["fluid"] and res["imb"]
    assert set(res["parts"]) == {"dem", "lorentz_e", "walls"}
    assert not {"lbm", "imb_map", "imb_force"} & set(res["timings"])
    assert not {"lbm.solver", "lbm.imb", "lbm.kernels"} & set(res["lbm"]), res["lbm"]


def test_uncharged_scene_never_builds_em_or_computes_coulomb(tmp_path, monkeypatch):
    from coupling import em

    def forbidden(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("EM evaluated in a scene without charges")

    monkeypatch.setattr(em.ElectromagneticForces, "compute", forbidden)
    for name in ("pair_fields_direct", "pair_fields_direct_serial", "pair_fields_cells"):
        if hasattr(em, name):
            monkeypatch.setattr(em, name, forbidden)
    d = two_particles(scene_dict(), (0.0, 0.0))
    summary, sim = run(d, tmp_path)
    assert sim.em is None
    check_summary(summary, {"dem", "lbm", "imb", "walls"})
    assert "em" not in summary.timings_s
    assert np.all(sim._em_force == 0.0)


def test_one_charge_has_no_coulomb_two_charges_do(tmp_path):
    s1, _ = run(two_particles(scene_dict(fields={}), (1e-16, 0.0)), tmp_path / "one")
    assert not EM_TERMS & set(s1.active_parts)  # no field, one charge: nothing to compute
    s2, sim2 = run(two_particles(scene_dict(fields={}), (1e-16, 1e-16)), tmp_path / "two")
    check_summary(s2, {"dem", "lbm", "imb", "walls", "coulomb"})
    assert s2.timings_s["em"] > 0.0
    assert sim2.em is not None and sim2.em.electric_field is None


def test_coulomb_disabled_is_not_built(tmp_path):
    d = two_particles(scene_dict(coulomb={"enabled": False}), (1e-16, 1e-16))
    summary, sim = run(d, tmp_path)
    check_summary(summary, {"dem", "lbm", "imb", "walls", "lorentz_e"})
    assert sim.em.coulomb is False


def test_no_magnetic_field_skips_the_magnetic_term(tmp_path):
    """Without a [fields.magnetic] section there is no magnetic term; a B that is zero at
    all times is refused by the scene, naming the key (a section that does nothing)."""
    fields = {"electric": BASE["fields"]["electric"]}
    summary, sim = run(scene_dict(fields=fields), tmp_path / "b0")
    check_summary(summary, {"dem", "lbm", "imb", "walls", "lorentz_e"})
    assert sim.em.magnetic_field is None
    zero = {**fields, "magnetic": {"amplitude_t": [0.0, 0.0, 0.0], "frequency_hz": 50.0}}
    with pytest.raises(SceneError, match="fields.magnetic.amplitude_t"):
        scene_from_dict(scene_dict(fields=zero))
    # positive control: a non-zero B is built and listed
    fields["magnetic"] = {"amplitude_t": [0.0, 0.0, 1e-3], "frequency_hz": 50.0}
    summary, sim = run(scene_dict(fields=fields), tmp_path / "b1")
    assert "lorentz_b" in summary.active_parts and sim.em.magnetic_field is not None


def test_fluid_only_scene_never_opens_liggghts(tmp_path, monkeypatch):
    from coupling import liggghts

    def forbidden(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("LIGGGHTS opened for a fluid-only scene")

    monkeypatch.setattr(liggghts.Liggghts, "__init__", forbidden)
    d = scene_dict(output={"particles_interval": 1, "fields_interval": 2})
    for key in ("particles", "dem", "fields"):
        d.pop(key)
    summary, sim = run(d, tmp_path)
    assert sim.dem is None and sim.imb is None and sim.em is None
    check_summary(summary, {"lbm"})
    assert "liggghts_log" not in summary.outputs
    assert not {"dem", "em", "imb_map", "imb_force"} & set(summary.timings_s)
    assert not (tmp_path / "liggghts.log").exists()


def test_full_scene_summary_times_every_active_part(tmp_path):
    summary, _ = run(scene_dict(), tmp_path)
    check_summary(summary, {"dem", "lbm", "imb", "walls", "lorentz_e"})
    for part in ("lbm", "imb_map", "imb_force", "em", "dem", "orchestration"):
        assert summary.timings_s[part] > 0.0, part
    text = summary.format()
    assert "active: dem, lbm, imb, lorentz_e, walls" in text
