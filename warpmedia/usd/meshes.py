"""Meshes and implicit gprims of a stage read into per-prototype geometry: triangles, normals, primvars by corner, subsets.

A mixin of the loader's stage reader (it uses the reader's ``get``, ``warn``,
``error`` and ``time``). A subdivision surface (catmullClark is USD's fallback
scheme) is refined by :func:`warpmedia.usd.geometry.catmull_clark` once the
number of its placed instances is known: every subdivision surface of a stage
gets the same level, the deepest (at most ``MAX_SUBDIVISION_LEVEL``) whose
faces, all instances counted, fit ``SUBDIVISION_FACE_BUDGET``.
"""

from dataclasses import dataclass, field

import numpy as np

from .geometry import INTERPOLATIONS, catmull_clark, corner_indices, cube_mesh, cylinder_mesh, element_count, fan_corners, plane_mesh, sphere_mesh, vertex_normals

UV_TYPES = ("texCoord2f[]", "texCoord2d[]", "texCoord2h[]", "float2[]", "double2[]", "half2[]")
# subdivision surfaces are refined while all of them, every instance counted, stay within this many faces
SUBDIVISION_FACE_BUDGET = 300_000
MAX_SUBDIVISION_LEVEL = 2


@dataclass
class _Geometry:
    """A mesh or gprim in its own space, read once and shared by all its instances."""

    points: np.ndarray  # (V, 3)
    triangles: np.ndarray  # (T, 3) point indices
    corners: np.ndarray  # (T, 3) positions in faceVertexIndices
    face: np.ndarray  # (T,) the face each triangle comes from
    n_faces: int
    subdivision: str = "none"
    normals: tuple = None  # (values (K, 3), indices (T, 3))
    uvs: tuple = None  # (values (K, 2), indices (T, 3)) of primvar st; other uv sets are in primvars
    subsets: list = field(default_factory=list)  # (name, face indices) of the materialBind family
    primvars: dict = field(default_factory=dict)  # name -> (values (K, d), indices (T, 3), interpolation) or None
    sizes: tuple = None  # (points, faces, corners): the element counts of each interpolation
    skinned: bool = False  # joint influences, but no SkelRoot to pose them
    level: int = 0  # Catmull-Clark refinements applied
    raw: tuple = None  # the authored polygons, kept to refine a subdivision surface later


class MeshReading:
    """Reading meshes and gprims into :class:`_Geometry`, shared by every instance of one prototype prim."""

    def read_geometry(self, prim):
        UsdGeom = self.UsdGeom
        if prim.IsA(UsdGeom.Mesh):
            geometry = self.read_mesh(prim)
        else:
            geometry = self.read_gprim(prim)
        if geometry is None:
            return None
        if not len(geometry.triangles):
            self.warn(prim, "no triangles: skipped")
            return None
        return geometry

    def read_mesh(self, prim):
        """A mesh's control geometry (level 0); subdivision surfaces are refined later, once their instance count is known."""
        UsdGeom = self.UsdGeom
        mesh = UsdGeom.Mesh(prim)
        points = self.get(mesh.GetPointsAttr())
        counts = self.get(mesh.GetFaceVertexCountsAttr())
        indices = self.get(mesh.GetFaceVertexIndicesAttr())
        if points is None or counts is None or indices is None:
            self.warn(prim, "mesh without points or faces: skipped")
            return None
        points = np.array(points, dtype=np.float64).reshape(-1, 3)
        skinned = self.skinned.get(prim.GetPath())
        if skinned is not None and len(skinned) == len(points):
            points = skinned  # already posed and in world space
        counts = np.array(counts, dtype=np.int64)
        indices = np.array(indices, dtype=np.int64)
        if counts.sum() != len(indices):
            raise self.error(prim, f"faceVertexCounts sum to {counts.sum()} but there are {len(indices)} faceVertexIndices")
        if len(indices) and (indices.min() < 0 or indices.max() >= len(points)):
            raise self.error(prim, "faceVertexIndices out of range of points")
        if np.any(counts < 3):
            self.warn(prim, f"{int(np.sum(counts < 3))} faces with fewer than 3 vertices: skipped")
        holes = self.get(mesh.GetHoleIndicesAttr())
        holes = np.array(holes, dtype=np.int64) if holes is not None and len(holes) else None
        left_handed = self.get(mesh.GetOrientationAttr(), "rightHanded") == UsdGeom.Tokens.leftHanded
        scheme = str(self.get(mesh.GetSubdivisionSchemeAttr(), "catmullClark"))
        raw = (points, counts, indices, holes, left_handed, scheme, skinned is not None)
        return self.mesh_geometry(prim, raw, 0)

    def shading_primvars(self, prim):
        """(name, width) of the primvars shading reads: displayColor, displayOpacity and every texture-coordinate set."""
        names = [("displayColor", 3), ("displayOpacity", 1)]
        for primvar in self.UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithValues():
            type_name = str(primvar.GetTypeName())
            if type_name in UV_TYPES:
                names.append((primvar.GetPrimvarName(), 2))
        return names

    def refinable_primvars(self, prim, sizes):
        """{name: (flattened values, interpolation, width)} of the primvars refined with a subdivision surface."""
        out = {}
        n_points, n_faces, n_corners = sizes
        for name, width in self.shading_primvars(prim):
            primvar = self.UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
            if not primvar or not primvar.HasValue():
                continue
            interpolation = str(primvar.GetInterpolation())
            values = primvar.ComputeFlattened(self.time)
            if values is None or interpolation not in INTERPOLATIONS:
                continue
            values = np.array(values, dtype=np.float64).reshape(-1, width)
            if len(values) < element_count(interpolation, n_points, n_faces, n_corners):
                self.warn(prim, f"primvars:{name} has {len(values)} values for {interpolation} interpolation where {element_count(interpolation, n_points, n_faces, n_corners)} are needed: ignored")
                continue
            out[name] = (values, interpolation, width)
        return out

    def mesh_geometry(self, prim, raw, level):
        """Triangles, normals, primvars by corner and subsets of a mesh, after ``level`` Catmull-Clark refinements."""
        points, counts, indices, holes, left_handed, scheme, skinned = raw
        n_faces = len(counts)
        origin = np.arange(n_faces)  # the authored face each face lies in
        refined = {}
        if level:
            primvars = self.refinable_primvars(prim, (len(points), n_faces, len(indices)))
            face_of_corner = np.repeat(np.arange(n_faces), counts)
            if holes is not None:  # hole faces are dropped before refining: their edges become boundaries
                keep = ~np.isin(origin, holes)
                corner_keep = keep[face_of_corner]
                counts, indices, origin = counts[keep], indices[corner_keep], origin[keep]
                primvars = {k: (v[corner_keep] if i == "faceVarying" else v, i, w) for k, (v, i, w) in primvars.items()}
                holes = None
            columns = [points] + [v for v, i, _ in primvars.values() if i in ("vertex", "varying")]
            stacked = np.concatenate(columns, axis=1)
            face_varying = [v for v, i, _ in primvars.values() if i == "faceVarying"]
            for _ in range(level):
                stacked, counts, indices, face_varying, parent = catmull_clark(stacked, counts, indices, face_varying, sharp_corners=self.sharp_corners(prim))
                origin = origin[parent]
            points, at = stacked[:, :3], 3
            fv = iter(face_varying)
            for name, (values, interpolation, width) in primvars.items():
                if interpolation in ("vertex", "varying"):
                    refined[name] = (stacked[:, at : at + width], interpolation)
                    at += width
                elif interpolation == "faceVarying":
                    refined[name] = (next(fv), interpolation)
                else:
                    refined[name] = (values, interpolation)
        corners, face = fan_corners(counts)
        face = origin[face]
        if holes is not None:
            keep = ~np.isin(face, holes)
            corners, face = corners[keep], face[keep]
        if left_handed:
            corners = corners[:, ::-1].copy()
        triangles = indices[corners].reshape(-1, 3)
        geometry = _Geometry(points, triangles, corners, face, n_faces, subdivision=scheme, level=level, raw=raw)
        sizes = (len(points), n_faces, len(indices))
        geometry.sizes = sizes
        if scheme != "none" or (skinned and self.authored_normals(prim)):
            # USD ignores authored normals on subdivision surfaces, whose limit surface is smooth; a skinned mesh's
            # authored normals are of its rest pose, so the posed surface's smooth normals stand in for both
            geometry.normals = (vertex_normals(points, triangles), triangles.copy())
        else:
            mesh = self.UsdGeom.Mesh(prim)
            primvar = self.UsdGeom.PrimvarsAPI(prim).GetPrimvar("normals")
            if primvar and primvar.HasValue():
                geometry.normals = self.primvar_by_corner(prim, primvar, geometry, sizes, 3)
            elif mesh.GetNormalsAttr().HasValue():
                values = self.get(mesh.GetNormalsAttr())
                geometry.normals = self.by_corner(prim, "normals", values, str(mesh.GetNormalsInterpolation()), None, geometry, sizes, 3)
            if geometry.normals is not None:
                geometry.normals = (_unit_rows(geometry.normals[0]), geometry.normals[1])
        primvars = self.UsdGeom.PrimvarsAPI(prim)
        for name, width in self.shading_primvars(prim):
            if level:
                if name not in refined:
                    continue
                values, interpolation = refined[name]
                read = self.by_corner(prim, name, values, interpolation, None, geometry, sizes, width)
            else:
                primvar = primvars.GetPrimvar(name)
                if not primvar or not primvar.HasValue():
                    continue
                interpolation = str(primvar.GetInterpolation())
                read = self.primvar_by_corner(prim, primvar, geometry, sizes, width)
            geometry.primvars[name] = None if read is None else read + (interpolation,)
            if name == "st" and read is not None:
                geometry.uvs = read
        for subset in self.UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets():
            if str(self.get(subset.GetElementTypeAttr(), "face")) != "face":
                continue
            faces = np.array(self.get(subset.GetIndicesAttr(), []), dtype=np.int64)
            if len(faces) and (faces.min() < 0 or faces.max() >= n_faces):
                self.warn(subset.GetPrim(), "GeomSubset indices out of range of the mesh's faces: the out-of-range ones are ignored")
                faces = faces[(faces >= 0) & (faces < n_faces)]
            geometry.subsets.append((subset.GetPrim().GetName(), faces))
        geometry.skinned = not skinned and prim.HasAPI(self.UsdSkel.BindingAPI) and bool(self.UsdSkel.BindingAPI(prim).GetJointIndicesPrimvar())
        return geometry

    def sharp_corners(self, prim):
        """USD's interpolateBoundary: edgeAndCorner (the fallback) keeps corners; edgeOnly smooths them too."""
        mesh = self.UsdGeom.Mesh(prim)
        rule = str(self.get(mesh.GetInterpolateBoundaryAttr(), "edgeAndCorner"))
        if rule == "none":
            self.warn(prim, "interpolateBoundary none is refined as edgeAndCorner (its boundary faces are drawn)", "meshes")
        return rule != "edgeOnly"

    def has_creases(self, prim):
        mesh = self.UsdGeom.Mesh(prim)
        return any(attr.HasAuthoredValue() and len(self.get(attr, [])) for attr in (mesh.GetCreaseIndicesAttr(), mesh.GetCornerIndicesAttr()))

    def authored_normals(self, prim):
        primvar = self.UsdGeom.PrimvarsAPI(prim).GetPrimvar("normals")
        return bool(primvar and primvar.HasValue()) or self.UsdGeom.Mesh(prim).GetNormalsAttr().HasValue()

    def subdivision_level(self):
        """One refinement level for every subdivision surface: the deepest whose placed faces, all together, fit the budget."""
        faces = sum(len(d.geometry.raw[1]) * sum(len(f) for f in d.frames) for d in self.draws.values() if self.refinable(d.geometry))
        level = 0
        while faces and level < MAX_SUBDIVISION_LEVEL and faces * 4 ** (level + 1) <= SUBDIVISION_FACE_BUDGET:
            level += 1
        return level

    @staticmethod
    def refinable(geometry):
        return geometry.raw is not None and geometry.subdivision in ("catmullClark", "loop")

    def refine(self, draw, level):
        """A subdivision surface's geometry after ``level`` Catmull-Clark refinements (shared by its draws)."""
        geometry = draw.geometry
        if level == 0 or not self.refinable(geometry):
            return geometry
        key = (id(geometry), level)
        if key not in self.refined:
            self.refined[key] = self.mesh_geometry(draw.prim, geometry.raw, level)
        return self.refined[key]

    def primvar_by_corner(self, prim, primvar, geometry, sizes, width):
        indices = primvar.GetIndices(self.time) if primvar.IsIndexed() else None
        return self.by_corner(prim, primvar.GetPrimvarName(), primvar.Get(self.time), str(primvar.GetInterpolation()), indices, geometry, sizes, width)

    def by_corner(self, prim, name, values, interpolation, indices, geometry, sizes, width):
        """(values (K, width), indices (T, 3)) of a primvar for each triangle corner; None (warned) if malformed."""
        if values is None:
            return None
        if interpolation not in INTERPOLATIONS:
            self.warn(prim, f"{name} has an unknown interpolation {interpolation}: ignored")
            return None
        values = np.array(values, dtype=np.float64).reshape(-1, width)
        n_points, n_faces, n_corners = sizes
        expected = element_count(interpolation, n_points, n_faces, n_corners)
        elements = np.arange(len(values)) if indices is None else np.array(indices, dtype=np.int64)
        if len(elements) < expected or (len(elements) and (elements.min() < 0 or elements.max() >= len(values))):
            self.warn(prim, f"{name} has {len(elements)} {'indices' if indices is not None else 'values'} for {interpolation} interpolation where {expected} are needed: ignored")
            return None
        return values, elements[corner_indices(interpolation, geometry.triangles, geometry.corners, geometry.face)]

    def read_gprim(self, prim):
        UsdGeom = self.UsdGeom
        if prim.IsA(UsdGeom.Cube):
            v, t = cube_mesh(float(self.get(UsdGeom.Cube(prim).GetSizeAttr(), 2.0)))
        elif prim.IsA(UsdGeom.Sphere):
            v, t = sphere_mesh(float(self.get(UsdGeom.Sphere(prim).GetRadiusAttr(), 1.0)))
        elif prim.IsA(UsdGeom.Plane):
            p = UsdGeom.Plane(prim)
            v, t = plane_mesh(float(self.get(p.GetWidthAttr(), 2.0)), float(self.get(p.GetLengthAttr(), 2.0)), str(self.get(p.GetAxisAttr(), "Z")))
        elif prim.IsA(UsdGeom.Cylinder):
            c = UsdGeom.Cylinder(prim)
            v, t = cylinder_mesh(float(self.get(c.GetRadiusAttr(), 1.0)), float(self.get(c.GetHeightAttr(), 2.0)), str(self.get(c.GetAxisAttr(), "Z")), apex=False)
        else:
            c = UsdGeom.Cone(prim)
            v, t = cylinder_mesh(float(self.get(c.GetRadiusAttr(), 1.0)), float(self.get(c.GetHeightAttr(), 2.0)), str(self.get(c.GetAxisAttr(), "Z")), apex=True)
        if self.get(UsdGeom.Gprim(prim).GetOrientationAttr()) == UsdGeom.Tokens.leftHanded:
            t = t[:, ::-1]
        t = np.ascontiguousarray(t, dtype=np.int64)
        geometry = _Geometry(np.asarray(v, dtype=np.float64), t, np.arange(t.size).reshape(-1, 3), np.arange(len(t)), len(t))
        geometry.sizes = (len(v), len(t), t.size)
        for name, width in (("displayColor", 3), ("displayOpacity", 1)):
            primvar = UsdGeom.PrimvarsAPI(prim).GetPrimvar(name)
            if primvar and primvar.HasValue():
                if str(primvar.GetInterpolation()) != "constant":
                    self.warn(prim, f"{primvar.GetInterpolation()} {name} on an implicit gprim (it has no faces of its own): its first value is used")
                value = np.array(primvar.ComputeFlattened(self.time), dtype=np.float64).reshape(-1, width)[:1]
                geometry.primvars[name] = (value, np.zeros_like(t), "constant")
        return geometry


def _unit_rows(v):
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(length > 0, length, 1.0)
