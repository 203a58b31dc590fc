"""Reading meshes (files in every gmsh format, the in-memory model) and naming what is wrong."""
import numpy as np
import pytest

from magase import Mesh
from magase.errors import MeshError, MissingGroupError

from conftest import gmsh_two_blocks, shared_file


def _write(tmp_path, version, binary):
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("sq")
        s = gmsh.model.occ.addRectangle(0, 0, 0, 2, 1)
        h = gmsh.model.occ.addDisk(1, 0.5, 0, 0.25, 0.25)
        gmsh.model.occ.cut([(2, s)], [(2, h)])
        gmsh.model.occ.synchronize()
        surf = gmsh.model.getEntities(2)[0][1]
        gmsh.model.addPhysicalGroup(2, [surf], 7, name="plate")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.2)
        gmsh.model.mesh.generate(2)
        gmsh.option.setNumber("Mesh.MshFileVersion", version)
        gmsh.option.setNumber("Mesh.Binary", int(binary))
        path = tmp_path / f"sq-{version}-{int(binary)}.msh"
        gmsh.write(str(path))
        ref = Mesh.from_gmsh()
    finally:
        gmsh.finalize()
    return path, ref


@pytest.mark.parametrize("version,binary", [(2.2, False), (2.2, True), (4.1, False), (4.1, True)])
def test_every_msh_format_reads_the_same(tmp_path, version, binary):
    path, ref = _write(tmp_path, version, binary)
    m = Mesh.from_file(path)
    assert m.groups == {"plate": 7}
    assert len(m.points) == len(ref.points) and len(m.triangles) == len(ref.triangles)
    assert m.group_area("plate") == pytest.approx(2.0 - np.pi * 0.25**2, rel=2e-2)
    assert m.group_area("plate") == pytest.approx(ref.group_area("plate"), rel=1e-12)
    assert len(m.loops) == 2  # outer boundary and the hole
    assert len(m.boundary_edges) == sum(len(l) for l in m.loops)


def test_length_unit_scales_to_mm(tmp_path):
    path, ref = _write(tmp_path, 4.1, False)
    m = Mesh.from_file(path, length_unit="cm")
    assert m.group_area("plate") == pytest.approx(100 * ref.group_area("plate"))


def test_in_memory_model_topology():
    m = gmsh_two_blocks(hole=0.3)
    assert set(m.groups) == {"ela", "C1", "C2", "M1", "M2"}
    assert len(m.loops) == 2
    # every edge is in one or two triangles, boundary edges in exactly one
    assert set(np.unique(m.edge_tri_count)) <= {1, 2}
    assert (m.areas > 0).all()
    # triangles are counter-clockwise after reading
    p, t = m.points, m.triangles
    cross = (p[t[:, 1], 0] - p[t[:, 0], 0]) * (p[t[:, 2], 1] - p[t[:, 0], 1]) - \
            (p[t[:, 1], 1] - p[t[:, 0], 1]) * (p[t[:, 2], 0] - p[t[:, 0], 0])
    assert (cross > 0).all()


def test_published_meshes_load():
    m = Mesh.from_file(shared_file("meshes", "beam-w2dip.msh"), length_unit="cm")
    assert set(m.groups) == {"ela", "M1", "M2", "C1", "C2"}
    assert len(m.loops) == 1
    m = Mesh.from_file(shared_file("meshes", "cell-lc025.msh"))
    assert set(m.groups) == {"Elastic", "Magnetic"}
    assert len(m.loops) == 5


SQUARE = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)


def test_missing_group_lists_those_present():
    m = Mesh.from_arrays(SQUARE, [[0, 1, 2], [0, 2, 3]], [1, 1], {"ela": 1})
    with pytest.raises(MissingGroupError, match=r"'magnet'.*'ela'"):
        m.triangles_of("magnet")


def test_degenerate_triangle_named():
    pts = np.vstack([SQUARE, [[2, 0]]])
    with pytest.raises(MeshError, match="degenerate triangle 2"):
        Mesh.from_arrays(pts, [[0, 1, 2], [0, 2, 3], [0, 1, 4]])


def test_inverted_triangle_named():
    pts = np.vstack([SQUARE, [[2, 0], [2, 1]]])
    with pytest.raises(MeshError, match="inverted triangle 2"):
        Mesh.from_arrays(pts, [[0, 1, 2], [0, 2, 3], [1, 5, 4]])


def test_zero_length_edge_named():
    pts = np.vstack([SQUARE, [[1, 1]]])
    with pytest.raises(MeshError, match="zero-length edge"):
        Mesh.from_arrays(pts, [[0, 1, 2], [0, 2, 3], [2, 4, 3]])


def test_unused_node_named():
    pts = np.vstack([SQUARE, [[5, 5]]])
    with pytest.raises(MeshError, match="node 4"):
        Mesh.from_arrays(pts, [[0, 1, 2], [0, 2, 3]])


def test_non_planar_mesh_named():
    pts = np.c_[SQUARE, [0, 0, 0.5, 0]]
    with pytest.raises(MeshError, match="not planar: node 2"):
        Mesh.from_arrays(pts, [[0, 1, 2], [0, 2, 3]])


def test_unreadable_file_named(tmp_path):
    bad = tmp_path / "broken.msh"
    bad.write_text("$MeshFormat\nthis is not a mesh\n")
    with pytest.raises(MeshError, match="broken.msh"):
        Mesh.from_file(bad)
    with pytest.raises(MeshError, match="no such mesh file"):
        Mesh.from_file(tmp_path / "absent.msh")
