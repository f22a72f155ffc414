"""Material-removal simulation: stock validation, clean path in band, and the
mesh-vs-analytic cross-check of the deviation."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import camkit
from camkit.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"
SURFACE = ROOT / "data" / "paper_example.json"


@pytest.fixture(scope="module")
def paper_run():
    return camkit.run(str(PIPELINE), write=False, progress=False)


@pytest.fixture(scope="module")
def clean_sim(paper_run):
    from camkit.removal.compare import deviation_map
    from camkit.removal.mesh import to_trimesh
    from camkit.removal.simulate import machine
    from camkit.removal.stock import offset_stock
    from camkit.toolpath.frames import tool_side_sign

    s = paper_run.surface
    side = tool_side_sign(s, "auto")
    stock = offset_stock(s, side, 0.05)
    p = paper_run.passes[0]
    band = 0.03
    sim = machine(stock, p.tips, p.axes, 0.3, 3.0, surface=s, band=band)
    dm = deviation_map(sim.mesh, s, side, n=161, band=band, gouge_tolerance=0.001,
                       tolerance=0.01, stock_mesh=to_trimesh(stock))
    return sim, dm, p


# ------------------------------------------------------------------ stock
def _cube_tm(size=1.0):
    import trimesh

    return trimesh.creation.box(extents=(size, size, size))


def test_stl_stock_accepts_closed_mesh(tmp_path):
    from camkit.removal.stock import stl_stock

    path = tmp_path / "good.stl"
    _cube_tm(2.0).export(path)
    man = stl_stock(path)
    assert man.volume() == pytest.approx(8.0, rel=1e-6)


def test_stl_stock_merges_a_soup(tmp_path):
    import trimesh

    from camkit.removal.stock import stl_stock

    box = _cube_tm(1.0)
    tri = box.vertices[box.faces]                 # every triangle with its own vertices
    soup = trimesh.Trimesh(vertices=tri.reshape(-1, 3),
                           faces=np.arange(len(tri) * 3).reshape(-1, 3), process=False)
    path = tmp_path / "soup.stl"
    path.write_bytes(soup.export(file_type="stl"))
    man = stl_stock(path)
    assert not man.is_empty() and man.volume() == pytest.approx(1.0, rel=1e-6)


def test_stl_stock_refuses_open_mesh(tmp_path):
    import trimesh

    from camkit.removal.stock import stl_stock

    box = _cube_tm(1.0)
    open_box = trimesh.Trimesh(vertices=box.vertices, faces=box.faces[:-2], process=False)
    path = tmp_path / "open.stl"
    path.write_bytes(open_box.export(file_type="stl"))
    with pytest.raises(InputError, match=r"open\.stl.*not watertight"):
        stl_stock(path)


def test_stl_stock_refuses_garbage_and_missing(tmp_path):
    from camkit.removal.stock import stl_stock

    bad = tmp_path / "junk.stl"
    bad.write_bytes(b"solid x\nthis is not an stl\n")
    with pytest.raises(InputError, match="junk.stl"):
        stl_stock(bad)
    with pytest.raises(InputError, match="missing.stl"):
        stl_stock(tmp_path / "missing.stl")


@pytest.mark.slow
def test_box_and_offset_stock_cover_the_surface(paper_run):
    from camkit.removal.stock import box_stock, offset_stock, surface_samples
    from camkit.toolpath.frames import tool_side_sign

    s = paper_run.surface
    pts, _ = surface_samples(s, 41)
    box = box_stock(s, 0.2)
    lo = np.asarray(box.bounding_box()[:3])
    hi = np.asarray(box.bounding_box()[3:])
    flat = pts.reshape(-1, 3)
    assert np.all(flat > lo) and np.all(flat < hi)
    side = tool_side_sign(s, "auto")
    off = offset_stock(s, side, 0.05)
    assert off.status().name == "NoError" and off.volume() > 0
    with pytest.raises(InputError):
        offset_stock(s, side, -1.0)


# ------------------------------------------------------------------ simulation
@pytest.mark.slow
def test_clean_path_stays_in_band(clean_sim):
    """camkit's own APT path keeps gouge_tolerance; the simulation may add at most its
    resolution (circumscribed facets r(1/cos(pi/n) - 1), coarsening, hull sagitta)."""
    sim, dm, _ = clean_sim
    assert sim.facet_error == pytest.approx(0.3 * (1 / np.cos(np.pi / 64) - 1))
    assert sim.resolution < 0.001
    assert dm.stats["n_in_band"] > 1000
    assert dm.stats["n_gouge_beyond_band"] == 0
    assert dm.stats["max_gouge"] <= 0.001 + sim.resolution
    assert np.all(dm.deviation[dm.in_band] >= -(0.001 + sim.resolution))
    assert sim.mesh.is_watertight
    assert sim.removed_volume > 0


@pytest.mark.slow
def test_mesh_deviation_agrees_with_analytic(clean_sim):
    """Route 1: machined manifold mesh + rays. Route 2: the same rays against every
    posed cylinder of the machine's interpolation (lerp/slerp) sampled 40 times per
    GOTO step. On the flat-bottom contacts (where both are in band) they agree within the
    simulation's resolution (99 %) and within 3x it everywhere (the excess factor is the
    rim's facet error seen along a ray nearly tangent to the disc's edge)."""
    from camkit.motion.linear import interpolate_tip_axis
    from camkit.removal.compare import analytic_deviation

    sim, dm, p = clean_sim
    s = np.linspace(0.0, 1.0, 41)[:-1]
    tt, aa = interpolate_tip_axis(p.tips[:-1, None], p.axes[:-1, None], p.tips[1:, None],
                                  p.axes[1:, None], s[None, :])
    T = np.concatenate([tt.reshape(-1, 3), p.tips[-1:]])
    A = np.concatenate([aa.reshape(-1, 3), p.axes[-1:]])
    sel = dm.in_band
    ad, bottom = analytic_deviation(dm.points[sel], dm.normals[sel], T, A, 0.3, 3.0, dm.band)
    both = bottom & (np.abs(ad) < dm.band)
    assert both.sum() > 1000
    diff = dm.deviation[sel][both] - ad[both]
    assert np.percentile(np.abs(diff), 99) <= sim.resolution
    assert np.abs(diff).max() <= 3 * sim.resolution
    # the mesh route is conservative up to the coarsening: circumscribed facets and hulls
    # only over-cut; only merged poses (within coarsen_tol) can leave material
    assert diff.max() <= sim.coarsen_tol + 1e-5


@pytest.mark.slow
def test_coarsening_keeps_the_result(paper_run):
    """Resampling the exact motion 10x denser changes the hulls, not the deviation."""
    from camkit.removal.compare import deviation_map
    from camkit.removal.simulate import coarsen_poses, machine
    from camkit.removal.stock import offset_stock
    from camkit.toolpath.frames import tool_side_sign

    s = paper_run.surface
    side = tool_side_sign(s, "auto")
    motion = paper_run.passes[0].result.motion
    t, a = motion.tip_axis(np.linspace(*motion.domain, 3000))
    keep = coarsen_poses(t, a, 1e-4, 0.3)
    assert 20 < len(keep) < 1000 and keep[0] == 0 and keep[-1] == 2999
    stock = offset_stock(s, side, 0.05)
    sim = machine(stock, t, a, 0.3, 3.0, surface=s, band=0.03)
    dm = deviation_map(sim.mesh, s, side, n=121, band=0.03)
    assert sim.n_poses == 3000 and sim.n_hulls < 1000
    assert dm.stats["max_gouge"] <= 0.001 + sim.resolution


@pytest.mark.slow
def test_machine_rejects_bad_cutter(paper_run):
    from camkit.removal.simulate import machine
    from camkit.removal.stock import box_stock

    with pytest.raises(ValueError):
        machine(box_stock(paper_run.surface, 0.1), np.zeros((2, 3)), np.tile([0, 0, 1.0], (2, 1)),
                -1.0, 1.0)


#: Largest difference of the deviation maps of a tiled and an untiled simulation.
TILE_AGREEMENT = 1e-7


@pytest.mark.slow
def test_tiles_give_the_same_machined_stock(paper_run, clean_sim):
    """2 x 2 tiles (overlapping, glued by one union) == one tile, seams included."""
    from camkit.removal.compare import deviation_map
    from camkit.removal.mesh import to_trimesh
    from camkit.removal.simulate import machine
    from camkit.removal.stock import offset_stock
    from camkit.toolpath.frames import tool_side_sign

    sim1, dm1, p = clean_sim
    s = paper_run.surface
    side = tool_side_sign(s, "auto")
    stock = offset_stock(s, side, 0.05)
    sim2 = machine(stock, p.tips, p.axes, 0.3, 3.0, surface=s, band=dm1.band, tiles=2)
    assert sim2.tiles == 2 and sim2.mesh.is_watertight
    assert sim2.removed_volume == pytest.approx(sim1.removed_volume, rel=1e-6)
    dm2 = deviation_map(sim2.mesh, s, side, n=161, band=dm1.band,
                        stock_mesh=to_trimesh(stock))
    # manifold3d 4 re-triangulates seams of a union, so the tiles agree to its float
    # noise (1.3e-8 seen), far below the comparison's resolution (~6e-4)
    assert np.nanmax(np.abs(dm2.deviation - dm1.deviation)) < TILE_AGREEMENT


def test_a_ball_end_leaves_the_analytic_scallop_on_a_plane():
    """Two parallel ball-end passes on a plane, tips (the ball's lowest points) on it,
    ``s`` apart: the machined stock between them stands ``R - sqrt(R^2 - (s/2)^2)`` high
    (within the slab's facet error), and no point is cut below the plane."""
    from camkit.removal.compare import deviation_map
    from camkit.removal.mesh import to_trimesh
    from camkit.removal.simulate import machine
    from camkit.removal.stock import offset_stock

    plane = camkit.load_surface({"name": "plane", "type": "bezier", "degree": [1, 1],
                                 "control_points": [[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]]]})
    R, s = 0.3, 0.3
    y = np.linspace(-0.2, 1.2, 50)
    passes = [np.stack([np.full_like(y, x), y, np.zeros_like(y)], axis=1) for x in (0.35, 0.35 + s)]
    up = np.tile([0.0, 0.0, 1.0], (len(y), 1))
    stock = offset_stock(plane, 1.0, 0.1)
    sim = machine(stock, passes, [up, up], R, 2.0, surface=plane, band=0.1, shape="ball")
    dm = deviation_map(sim.mesh, plane, 1.0, n=(121, 41), band=0.1, gouge_tolerance=0.001,
                       tolerance=0.01, stock_mesh=to_trimesh(stock))
    uv = dm.uv.reshape(121, 41, 2)
    d = dm.deviation.reshape(121, 41)
    mid = np.argmin(np.abs(uv[:, 0, 0] - (0.35 + s / 2)))
    exact = R - np.sqrt(R ** 2 - (s / 2) ** 2)                        # 0.0402
    got = np.nanmax(d[mid, 5:-5])
    assert got == pytest.approx(exact, abs=sim.facet_error + 1e-3)
    # under each pass the ball touches the plane: nothing left, nothing gouged
    on = np.argmin(np.abs(uv[:, 0, 0] - 0.35))
    assert np.nanmax(np.abs(d[on, 5:-5])) <= sim.facet_error + 1e-3
    assert np.nanmin(d) >= -sim.facet_error - 1e-9
