"""The library's value types are immutable, compare as the caches need, and are built by keyword.

`sonarmap.shared.SharedCache` keys its entries on the identity of immutable inputs (the arcs,
the grid, the rays): a value that could change after it was used as a key, or an array holder
that compared by contents, would hand a method another run's structures. So the array holders
results compare by identity (``eq=False``), the inputs ``ArcSet`` and ``Rays`` by their arrays
(and are unhashable), the small values (a grid, scores, configs) compare and hash by contents,
and none can be assigned to.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from sonarmap_plugins import atm, bu, dm, mp, pm, tbf, vt

import sonarmap as sm
from sonarmap.doi import Rays
from sonarmap.graph import arc_intersections
from sonarmap.grid import GridSpec, arc_cells, ray_cells
from sonarmap.metrics import Scores, reference_of
from sonarmap.run import Run
from sonarmap.triangulation import fuse_by_reading, triangulate_arcs

SPEC = GridSpec(origin=(-1.0, 0.0), resolution=0.1, shape=(20, 20))


def _arcs() -> sm.ArcSet:
    return sm.ArcSet.from_arrays(
        tx_xy=[[-0.3, 0.0], [0.3, 0.0]],
        path=[2.0, 2.0],
        phi_lo=[0.3, 1.2],
        phi_hi=[1.9, 2.8],
    )


def _rays() -> Rays:
    return Rays(origins=[[0.0, 0.0], [0.5, 0.0]], angles=[math.pi / 2, 1.0])


def _holders() -> list[object]:
    """One instance of every array-holding result type (compared by identity)."""
    arcs = _arcs()
    table = arc_intersections(arcs, [[0, 1]])
    run = Run(
        name="t",
        readings=sm.Readings.empty(sm.SensorArray.preset("nomad200-front3")),
        grid=SPEC,
        doi=_rays(),
        truth=shapely.LineString([(-1.0, 1.5), (1.0, 1.5)]),
    )
    holders: list[object] = [arc_cells(arcs, SPEC), ray_cells(SPEC, _rays()), table]
    holders.append(table.for_arc(0))
    holders.append(reference_of(run))
    holders.append(triangulate_arcs(arcs, [[0, 1]]))
    holders.append(fuse_by_reading(np.array([[0, 1]]), np.zeros((1, 2)), np.eye(2)[None], 2))
    holders.append(tbf.analyse(arcs, tbf.TBFConfig(), readings=None))
    return holders


def _values() -> list[object]:
    """One instance of every small value type (compared and hashed by contents)."""
    scores = Scores(mae=0.1, cdr_o=0.5, cdr_f=0.4, cdr_e=0.6, n_points=3, n_full=2, n_empty=1)
    configs = [m().default_config() for m in (pm.PM, vt.VT, dm.DM, mp.MP, bu.BU, tbf.TBF)]
    configs.append(atm.ATMConfig())
    return [SPEC, scores, _arcs().stats, _arcs()[0], *configs]


@pytest.mark.parametrize(
    "value",
    [v for v in [*_holders(), _arcs(), _rays(), *_values()] if dataclasses.fields(v)],
    ids=lambda v: type(v).__name__,
)
def test_no_field_can_be_assigned(value):  # (PMConfig has no field)
    for field in dataclasses.fields(value):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(value, field.name, getattr(value, field.name))


@pytest.mark.parametrize(
    "value", [*_holders(), _arcs(), _rays(), *_values()], ids=lambda v: type(v).__name__
)
def test_value_types_have_slots_and_no_instance_dict(value):
    # design.md: value objects are @dataclass(frozen=True, slots=True, kw_only=True); without
    # slots an instance carries a __dict__ and object.__setattr__ can add stray attributes
    assert not hasattr(value, "__dict__")
    with pytest.raises((AttributeError, TypeError)):
        object.__setattr__(value, "stray", 1)


@pytest.mark.parametrize("value", _holders(), ids=lambda v: type(v).__name__)
def test_array_holders_compare_by_identity(value):
    twin = dataclasses.replace(value)  # the same arrays in a new holder
    assert twin is not value
    assert value == value and value != twin  # no element-wise comparison of arrays


def test_arcs_and_rays_compare_by_their_arrays_and_are_unhashable():
    for make, change in ((_arcs, "path"), (_rays, "angles")):
        a, b = make(), make()
        assert a == b and a is not b
        arrays = {f.name: getattr(b, f.name) for f in dataclasses.fields(b)}
        arrays[change] = np.asarray(arrays[change]) + 0.25
        assert dataclasses.replace(b, **{change: arrays[change]}) != a
        with pytest.raises(TypeError):
            hash(a)


@pytest.mark.parametrize("value", _values(), ids=lambda v: type(v).__name__)
def test_small_values_compare_and_hash_by_contents(value):
    twin = dataclasses.replace(value)
    assert twin is not value and twin == value and hash(twin) == hash(value)


def test_value_types_are_built_by_keyword():
    with pytest.raises(TypeError):
        GridSpec((0.0, 0.0), 1.0, (2, 2))  # type: ignore[misc]
    with pytest.raises(TypeError):
        Scores(0.1, 0.5, 0.4, 0.6, 3, 2, 1)  # type: ignore[misc]
    with pytest.raises(TypeError):
        Rays([[0.0, 0.0]], [0.0])  # type: ignore[misc]
    with pytest.raises(TypeError):
        vt.VTConfig(4)  # type: ignore[misc]


def _public_dataclasses() -> list[type]:
    """Every public dataclass defined in sonarmap and sonarmap_plugins."""
    import importlib
    import inspect
    import pkgutil

    import sonarmap_plugins

    found = []
    for pkg in (sm, sonarmap_plugins):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if info.name.endswith("__main__"):
                continue
            mod = importlib.import_module(info.name)
            for name, obj in vars(mod).items():
                if (
                    inspect.isclass(obj)
                    and dataclasses.is_dataclass(obj)
                    and obj.__module__ == mod.__name__
                    and not name.startswith("_")
                ):
                    found.append(obj)
    return found


#: Records built by position today (unpacked like tuples); every other one takes keywords only.
POSITIONAL = {"Arc", "Fit", "Range", "Cost", "PolarContour"}


def test_every_public_dataclass_is_slotted_and_built_by_keyword():
    import inspect

    classes = _public_dataclasses()
    assert len(classes) > 50  # not vacuous: the library's value objects, configs, results
    for cls in classes:
        assert "__slots__" in vars(cls), cls.__qualname__  # design.md: slots=True
        kinds = {p.kind for p in inspect.signature(cls).parameters.values()}
        if cls.__name__ not in POSITIONAL:
            assert kinds <= {inspect.Parameter.KEYWORD_ONLY}, cls.__qualname__
    assert {c.__name__ for c in classes} >= POSITIONAL
