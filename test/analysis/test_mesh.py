"""The machined stock as a closed mesh: its volume is the stock's less the removed (no graph)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from engraver_ros.analysis.mesh import export_stl, stl_step, surface_mesh
from engraver_ros.core import MachineParams
from engraver_ros.core.workpiece import Stock, ZMap

MM = 1e-3
STOCK = Stock(min_xy_m=(0.0, 0.0), size_m=(10 * MM, 8 * MM, 5 * MM), top_z_m=0.0)
VOLUME = 10 * MM * 8 * MM * 5 * MM
TOOL = MachineParams().tool_table[1]  # the 90-degree V-bit


def grooved() -> ZMap:
    zmap = ZMap(STOCK, 0.02 * MM)
    zmap.cut(TOOL, (1 * MM, 4 * MM, -0.3 * MM), (9 * MM, 4.5 * MM, -0.3 * MM))
    return zmap


def mesh_of(zmap: ZMap, step: int = 1) -> trimesh.Trimesh:
    return trimesh.Trimesh(*surface_mesh(zmap, step), process=False)


def test_an_untouched_stock_is_its_box() -> None:
    mesh = mesh_of(ZMap(STOCK, 0.02 * MM))
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(VOLUME, rel=1e-12)
    np.testing.assert_allclose(mesh.bounds, [[0, 0, -5 * MM], [10 * MM, 8 * MM, 0]], atol=1e-15)


def test_a_grooved_stock_is_closed_and_holds_the_stock_less_the_removed_volume() -> None:
    """Every cell a vertex: the mesh's volume is the stock's less the cells' removed volume
    (the grid's linear surface over cell centres integrates as the cells' midpoint sum)."""
    zmap = grooved()
    mesh = mesh_of(zmap)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert VOLUME - mesh.volume == pytest.approx(zmap.removed_volume_m3(), rel=1e-9)
    assert mesh.bounds[0][2] == pytest.approx(-5 * MM) and mesh.bounds[1][2] == 0.0
    # every 3 cells, the lowest of each block: closed, and never shallower
    coarse = mesh_of(zmap, 3)
    assert coarse.is_watertight and VOLUME - coarse.volume > zmap.removed_volume_m3()
    top = coarse.vertices[coarse.vertices[:, 2] > STOCK.bottom_z_m, 2]
    assert float(top.min()) == pytest.approx(-0.3 * MM, abs=1e-9)


def test_the_step_keeps_the_triangles_in_bounds_and_bad_steps_are_refused(
        tmp_path: Path) -> None:
    zmap = grooved()
    step = stl_step(zmap, max_triangles=20_000)
    assert len(surface_mesh(zmap, step)[1]) <= 20_000 < len(surface_mesh(zmap, step - 1)[1])
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match='step must be a whole number of cells'):
            surface_mesh(zmap, bad)  # type: ignore[arg-type]
    written = export_stl(zmap, tmp_path / 'groove.stl', 4)
    read = trimesh.load_mesh(tmp_path / 'groove.stl')
    assert read.is_watertight
    assert read.volume == pytest.approx(written.volume, rel=1e-6)  # float32 in the file
    assert math.isclose(len(read.faces), len(written.faces))
