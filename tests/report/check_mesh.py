"""Independent check of needleplan's cortex map meshes (tests/report.rs runs it).

Reads a mesh with VTK's own legacy reader (.vtk, Debian python3-vtk9) or meshio (.ply,
python3-meshio), not with needleplan's code, and results.csv with the csv module;
prints one JSON object: the vertex and triangle counts, each array's range, and how
many vertices carry values that differ from their entry's row in results.csv.
usage: check_mesh.py MESH results.csv
"""
import csv
import json
import math
import sys

mesh_path, csv_path = sys.argv[1], sys.argv[2]
header = None
if mesh_path.endswith(".vtk"):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOLegacy import vtkPolyDataReader

    r = vtkPolyDataReader()
    r.SetFileName(mesh_path)
    r.ReadAllScalarsOn()
    r.Update()
    if not r.IsFilePolyData():
        sys.exit("not VTK PolyData")
    poly = r.GetOutput()
    header = r.GetHeader()
    points = vtk_to_numpy(poly.GetPoints().GetData())
    pdata = poly.GetPointData()
    point_data = {
        pdata.GetArrayName(i): vtk_to_numpy(pdata.GetArray(i))
        for i in range(pdata.GetNumberOfArrays())
    }
    tri = 0
    for i in range(poly.GetNumberOfCells()):
        tri += int(poly.GetCellType(i) == 5 and poly.GetCell(i).GetNumberOfPoints() == 3)
else:
    import meshio

    m = meshio.read(mesh_path)
    points = m.points
    point_data = m.point_data
    tri = sum(len(c.data) for c in m.cells if c.type == "triangle")
rows = {}
with open(csv_path, newline="") as f:
    for r in csv.DictReader(f):
        rows[int(r["id"])] = r


def num(s):
    return float(s) if s != "" else math.nan


pd = {k: [float(x) for x in v.ravel()] for k, v in point_data.items()}
out = {
    "header": header,
    "points": int(len(points)),
    "triangles": int(tri),
    "arrays": sorted(pd),
    "ranges": {},
    "csv_ranges": {},
    "mismatches": {},
    "with_entry": 0,
    "entries_seen": 0,
}
ids = pd["entry_id"]
out["with_entry"] = sum(1 for i in ids if i >= 0)
out["entries_seen"] = len({int(i) for i in ids if i >= 0})
for name, vals in pd.items():
    fin = [v for v in vals if not math.isnan(v)]
    out["ranges"][name] = [min(fin), max(fin)] if fin else None
    if name in ("entry_id", "status"):
        continue
    col = name
    cvals = [num(r[col]) for r in rows.values()]
    cfin = [v for v in cvals if not math.isnan(v)]
    out["csv_ranges"][name] = [min(cfin), max(cfin)] if cfin else None
    bad = 0
    for i, v in zip(ids, vals):
        want = num(rows[int(i)][col]) if i >= 0 else math.nan
        if math.isnan(want) != math.isnan(v):
            bad += 1
        elif not math.isnan(v) and abs(v - want) > 1e-5 * max(1.0, abs(want)):
            bad += 1
    out["mismatches"][name] = bad
# Status: 3 straight feasible, 2 curved only, 1 none, 0 no entry.
bad = 0
for i, s in zip(ids, pd["status"]):
    if i < 0:
        want = 0
    else:
        r = rows[int(i)]
        want = 3 if r["line_feasible"] == "true" else (2 if r["method"] != "" else 1)
    bad += int(s != want)
out["mismatches"]["status"] = bad
out["position_range"] = [
    [float(points[:, k].min()) for k in range(3)],
    [float(points[:, k].max()) for k in range(3)],
]
print(json.dumps(out))
