"""Parsing scenes: TOML text, files and nested dicts to a validated :class:`Scene`.

:func:`scene_from_dict` builds every section of the table (:mod:`coupling.scene.sections`),
collecting unknown keys (with a suggestion), missing keys and each section's problems, then
the :class:`Scene` (:mod:`coupling.scene.validation`); :func:`load_scene` and
:func:`scene_from_toml` read TOML first, :func:`bundled_scene` the scenes shipped in
``coupling/scenes``.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from coupling.materials import Material
from coupling.scene import sections
from coupling.scene.errors import SceneError, _join, _Problems, _show
from coupling.scene.validation import Scene

__all__ = [
    "bundled_scene",
    "bundled_scene_names",
    "bundled_scene_text",
    "load_scene",
    "scene_from_dict",
    "scene_from_toml",
]


def _suggest(key: str, allowed: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, allowed, n=1)
    hint = f"did you mean {close[0]!r}?; " if close else ""
    return f"unknown key ({hint}allowed: {', '.join(allowed)})"


def _table(data: Any, path: str, p: _Problems, allowed: Sequence[str],
           required: Sequence[str], skip: Sequence[str] = ()) -> dict[str, Any] | None:
    """The values of a section's table by key (arrays as tuples), checked against the
    section's ``allowed`` and ``required`` keys, every problem into ``p``; None when the
    section cannot be built from it (not a table, or a required key missing)."""
    if not isinstance(data, Mapping):
        p.add(path, f"must be a table (section), got {_show(data)}")
        return None
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in skip:
            continue
        if key not in allowed:
            p.add(_join(path, str(key)), _suggest(str(key), allowed))
            continue
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    missing = [name for name in required if name not in kwargs]
    for name in missing:
        p.add(_join(path, name), "missing (required)")
    return None if missing else kwargs


def _build(cls: type, data: Any, path: str, p: _Problems,
           skip: Sequence[str] = ()) -> Any:
    """Build section dataclass ``cls`` from a table, collecting every problem into ``p``."""
    fields_ = sections.section_fields(cls)
    required = [f.name for f in fields_ if f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING]
    kwargs = _table(data, path, p, [f.name for f in fields_], required, skip)
    if kwargs is None:
        return None
    try:
        return cls(**kwargs)
    except SceneError as err:
        p.items.extend(err.prefixed(path))
        return None


def _build_material(data: Any, path: str, p: _Problems) -> Material | None:
    """A ``[materials.NAME]`` table as a :class:`~coupling.materials.Material`, after the
    scene's own checks of it (:func:`~coupling.scene.sections.material_problems`), so that
    every problem is collected."""
    kwargs = _table(data, path, p, sections.MATERIAL_KEYS, sections.MATERIAL_KEYS)
    if kwargs is None:
        return None
    problems = sections.material_problems(kwargs)
    p.items.extend((_join(path, key), msg) for key, msg in problems)
    return None if problems else Material(**kwargs)


_TOP_KEYS = ("description", "domain", "fluid", "lattice", "particles", "packing", "materials",
             "dem", "fields", "coulomb", "biot_savart", "body_force", "gravity", "run",
             "output")


def scene_from_dict(d: Mapping[str, Any], *, source: str | None = None) -> Scene:
    """Validate a nested dict (the parsed TOML) and build the :class:`Scene`.

    Parameters
    ----------
    d
        Top-level table: the sections listed in the docstring of :mod:`coupling.scene`.
    source
        Name for messages (e.g. the file).

    Raises
    ------
    SceneError
        Listing every problem found, each with its key path.
    """
    p = _Problems()
    if not isinstance(d, Mapping):
        raise SceneError([("", f"a scene must be a table (dict), got {_show(d)}")], source)
    for key in d:
        if key not in _TOP_KEYS:
            p.add(str(key), _suggest(str(key), _TOP_KEYS))
    parts: dict[str, Any] = {}
    blocked = False

    def section(name: str, cls: type, required: bool, path: str | None = None,
                table: Mapping[str, Any] | None = None) -> None:
        nonlocal blocked
        src = d if table is None else table
        path = path or name
        if name not in src:
            if required:
                p.add(path, "missing (required section)")
                blocked = True
            return
        obj = _build(cls, src[name], path, p)
        if obj is None:
            blocked = True
        else:
            parts[name] = obj

    # domain: the kind picks the dataclass
    dom = d.get("domain")
    if dom is None:
        p.add("domain", "missing (required section)")
        blocked = True
    elif not isinstance(dom, Mapping):
        p.add("domain", f"must be a table (section), got {_show(dom)}")
        blocked = True
    else:
        kind = dom.get("kind")
        kinds = ", ".join(map(repr, sections.DOMAINS))
        if kind is None:
            p.add("domain.kind", f"missing (required: one of {kinds})")
            blocked = True
        elif kind not in sections.DOMAINS:
            p.add("domain.kind", f"unknown option {kind!r} (allowed: {kinds})")
            blocked = True
        else:
            obj = _build(sections.DOMAINS[kind], dom, "domain", p, skip=("kind",))
            blocked |= obj is None
            parts["domain"] = obj

    section("fluid", sections.Fluid, True)
    section("lattice", sections.Lattice, False)
    section("packing", sections.Packing, False)
    section("dem", sections.Dem, False)
    section("coulomb", sections.Coulomb, False)
    section("biot_savart", sections.BiotSavart, False)
    section("body_force", sections.BodyForce, False)
    section("gravity", sections.Gravity, False)
    run_table = d.get("run")
    if isinstance(run_table, Mapping) and "stop_when" in run_table:
        # the sub-table [run.stop_when] is a section of its own
        stop = _build(sections.StopWhen, run_table["stop_when"], "run.stop_when", p)
        blocked |= stop is None
        run_table = {k: v for k, v in run_table.items() if k != "stop_when"}
        if stop is not None:
            run_table["stop_when"] = stop
        section("run", sections.Run, True, table={"run": run_table})
    else:
        section("run", sections.Run, True)
    section("output", sections.Output, False)

    fields_ = d.get("fields", {})
    if not isinstance(fields_, Mapping):
        p.add("fields", f"must be a table (section), got {_show(fields_)}")
        blocked = True
    else:
        for key in fields_:
            if key not in ("electric", "magnetic"):
                p.add(f"fields.{key}", _suggest(str(key), ("electric", "magnetic")))
        section("electric", sections.ElectricField, False, "fields.electric", fields_)
        section("magnetic", sections.MagneticField, False, "fields.magnetic", fields_)

    particles: list[sections.Particle] = []
    raw_particles = d.get("particles", [])
    if not isinstance(raw_particles, list | tuple):
        p.add("particles", f"must be an array of tables [[particles]], got "
              f"{_show(raw_particles)}")
        blocked = True
    else:
        for i, item in enumerate(raw_particles):
            obj = _build(sections.Particle, item, f"particles[{i}]", p)
            if obj is None:
                blocked = True
            else:
                particles.append(obj)

    materials: dict[str, Material] = {}
    raw_materials = d.get("materials", {})
    if not isinstance(raw_materials, Mapping):
        p.add("materials", f"must be a table of [materials.NAME] tables, got "
              f"{_show(raw_materials)}")
        blocked = True
    else:
        for name, item in raw_materials.items():
            obj = _build_material(item, f"materials.{name}", p)
            if obj is None:
                blocked = True
            else:
                materials[str(name)] = obj

    description = d.get("description", "")
    if not isinstance(description, str):
        p.add("description", f"must be a string, got {_show(description)}")
        blocked = True

    if not blocked:
        try:
            scene = Scene(particles=tuple(particles), materials=materials,
                          description=description, **parts)
        except SceneError as err:
            p.items.extend(err.problems)
        else:
            if not p.items:
                return scene
    raise SceneError(p.items, source)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a TOML scene file.

    Raises
    ------
    SceneError
        If the file is not valid TOML or the scene is invalid (every problem listed).
    OSError
        If the file cannot be read.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    return scene_from_toml(text, source=str(path))


def scene_from_toml(text: str, *, source: str | None = None) -> Scene:
    """Parse and validate TOML text (see :func:`scene_from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError([("", f"not valid TOML: {err}")], source) from None
    return scene_from_dict(data, source=source)


def bundled_scene_names() -> list[str]:
    """Names of the scenes shipped in ``coupling/scenes`` (without ``.toml``)."""
    folder = resources.files("coupling") / "scenes"
    return sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".toml"))


def bundled_scene_text(name: str = "default") -> str:
    """TOML text of a bundled scene.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the bundled names).
    """
    names = bundled_scene_names()
    if not isinstance(name, str) or name not in names:
        raise ValueError(f"unknown bundled scene {name!r} (bundled: {', '.join(names)})")
    return (resources.files("coupling") / "scenes" / f"{name}.toml").read_text(encoding="utf-8")


def bundled_scene(name: str = "default") -> Scene:
    """Load a scene shipped with emlbdem (``coupling/scenes/<name>.toml``)."""
    return scene_from_toml(bundled_scene_text(name), source=f"bundled scene {name!r}")
