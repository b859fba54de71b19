#!/usr/bin/env python3
"""Writes the small hand-made seed files of tests/data/fuzz/<target>/ (run from the repo root)."""
import io
import json
import os
import struct
import zipfile

OUT = "tests/data/fuzz"
TET_V = [(0, 0, 0), (10, 0, 0), (0, 10, 0), (0, 0, 10)]
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
CUBE_V = [(x, y, z) for x in (0, 10) for y in (0, 10) for z in (0, 10)]
CUBE_Q = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


def put(target, name, data):
    os.makedirs(f"{OUT}/{target}", exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(f"{OUT}/{target}/{name}", "wb") as f:
        f.write(data)


def normal(a, b, c):
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def stl_ascii(v, f):
    s = "solid tet\n"
    for t in f:
        n = normal(*(v[i] for i in t))
        s += f" facet normal {n[0]} {n[1]} {n[2]}\n  outer loop\n"
        for i in t:
            s += f"   vertex {v[i][0]} {v[i][1]} {v[i][2]}\n"
        s += "  endloop\n endfacet\n"
    return s + "endsolid tet\n"


def stl_binary(v, f, header=b"binary tetrahedron"):
    b = header.ljust(80, b"\0") + struct.pack("<I", len(f))
    for t in f:
        b += struct.pack("<3f", *normal(*(v[i] for i in t)))
        for i in t:
            b += struct.pack("<3f", *v[i])
        b += b"\0\0"
    return b


def ply_header(fmt, nv, nf, vtype="float", ct="uchar", it="int"):
    return (
        f"ply\nformat {fmt} 1.0\ncomment tetrahedron\nelement vertex {nv}\n"
        f"property {vtype} x\nproperty {vtype} y\nproperty {vtype} z\n"
        f"element face {nf}\nproperty list {ct} {it} vertex_indices\nend_header\n"
    )


def model_xml(objects, build=True, unit="millimeter"):
    s = f'<?xml version="1.0" encoding="UTF-8"?>\n<model unit="{unit}" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">\n <resources>\n'
    for oid, body in objects:
        s += f'  <object id="{oid}" type="model">\n{body}  </object>\n'
    s += " </resources>\n"
    if build:
        s += ' <build>\n  <item objectid="1"/>\n </build>\n'
    return s + "</model>\n"


def mesh_xml(v, f):
    s = "   <mesh>\n    <vertices>\n"
    s += "".join(f'     <vertex x="{p[0]}" y="{p[1]}" z="{p[2]}"/>\n' for p in v)
    s += "    </vertices>\n    <triangles>\n"
    s += "".join(f'     <triangle v1="{t[0]}" v2="{t[1]}" v3="{t[2]}"/>\n' for t in f)
    return s + "    </triangles>\n   </mesh>\n"


def threemf(model, method=zipfile.ZIP_STORED):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as z:
        def add(name, text):
            zi = zipfile.ZipInfo(name, (1980, 1, 1, 0, 0, 0))
            zi.compress_type = method
            z.writestr(zi, text)
        add("[Content_Types].xml", '<?xml version="1.0" encoding="UTF-8"?>\n<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types"><Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/><Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>\n')
        add("_rels/.rels", '<?xml version="1.0" encoding="UTF-8"?>\n<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>\n')
        add("3D/3dmodel.model", model)
    return buf.getvalue()


# STL
put("stl", "tetrahedron-ascii.stl", stl_ascii(TET_V, TET_F))
put("stl", "tetrahedron-binary.stl", stl_binary(TET_V, TET_F))
put("stl", "tetrahedron-binary-header-solid.stl", stl_binary(TET_V, TET_F, b"solid but binary"))
quad = "solid q\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 1 1 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid q\n"
put("stl", "quad-facet-ascii.stl", quad)

# OBJ
obj = "# cube\no cube\n" + "".join(f"v {p[0]} {p[1]} {p[2]}\n" for p in CUBE_V)
put("obj", "cube-quads.obj", obj + "".join("f " + " ".join(str(i + 1) for i in q) + "\n" for q in CUBE_Q))
obj_t = "o cube\n" + "".join(f"v {p[0]} {p[1]} {p[2]}\n" for p in CUBE_V) + "vn 0 0 1\nvt 0 0\n"
obj_t += "".join(f"f {q[0]+1}/1/1 {q[1]+1}/1/1 {q[2]+1}/1/1\nf {q[0]+1}//1 {q[2]+1}//1 {q[3]+1}//1\n" for q in CUBE_Q)
put("obj", "cube-triangles-vt-vn.obj", obj_t)
obj_n = "g tet\n" + "".join(f"v {p[0]} {p[1]} {p[2]}\n" for p in TET_V) + "".join(f"f {t[0]-4} {t[1]-4} {t[2]-4}\n" for t in TET_F)
put("obj", "tetrahedron-negative-indices.obj", obj_n)

# PLY
ply_a = ply_header("ascii", 4, 4) + "".join(f"{p[0]} {p[1]} {p[2]}\n" for p in TET_V) + "".join(f"3 {t[0]} {t[1]} {t[2]}\n" for t in TET_F)
put("ply", "tetrahedron-ascii.ply", ply_a)
le = ply_header("binary_little_endian", 4, 4).encode() + b"".join(struct.pack("<3f", *p) for p in TET_V) + b"".join(struct.pack("<B3i", 3, *t) for t in TET_F)
put("ply", "tetrahedron-binary-le.ply", le)
be = ply_header("binary_big_endian", 4, 4, "double", "uint8", "uint32").encode() + b"".join(struct.pack(">3d", *p) for p in TET_V) + b"".join(struct.pack(">B3I", 3, *t) for t in TET_F)
put("ply", "tetrahedron-binary-be-double.ply", be)
ply_q = ply_header("ascii", 8, 6, "short", "uchar", "ushort") + "".join(f"{p[0]} {p[1]} {p[2]}\n" for p in CUBE_V) + "".join(f"4 {q[0]} {q[1]} {q[2]} {q[3]}\n" for q in CUBE_Q)
put("ply", "cube-quads-ascii-short.ply", ply_q)

# 3MF
put("threemf", "tetrahedron.3mf", threemf(model_xml([(1, mesh_xml(TET_V, TET_F))])))
put("threemf", "tetrahedron-deflated.3mf", threemf(model_xml([(1, mesh_xml(TET_V, TET_F))]), zipfile.ZIP_DEFLATED))
comp = model_xml([
    (2, mesh_xml(TET_V, TET_F)),
    (1, '   <components>\n    <component objectid="2"/>\n    <component objectid="2" transform="1 0 0 0 1 0 0 0 1 20 0 0"/>\n   </components>\n'),
], unit="centimeter")
put("threemf", "components-transform-cm.3mf", threemf(comp))
put("threemf", "no-build-inch.3mf", threemf(model_xml([(1, mesh_xml(TET_V, TET_F))], build=False, unit="inch")))

# Project JSON (the CLI's `cut @demo --section 85,45,5,1,0,0 --save`, plus variants)
base = {
    "version": 1,
    "source": {"path": None, "builtin": "demo-bear", "sha256": "32212ec84ffbd89c0aec39f327e49752e543699e7ebd71c7120a4cc44c405cee", "units": "mm", "scale": 179.5289161240904, "repair": False},
    "printer": {"build_volume_mm": [220.0, 220.0, 250.0], "nozzle_mm": 0.4, "default_clearance_mm": 0.3},
    "cuts": [{"id": 1, "target": "root", "params": {
        "section": {"center_mm": [85.0, 45.0, 5.0], "normal": [1.0, 0.0, 0.0], "radius_mm": 20.0},
        "center_method": "inscribed", "method": "exact",
        "connector": {"kind": "bolt", "bolt_ratio": 0.6666666666666666, "pitch_mm": None, "min_pitch_mm": 1.5, "length_mm": None, "clearance_mm": 0.3, "bolt_side": "m1", "handedness": "right", "min_wall_mm": 1.2},
        "collision": "revolve"}}],
    "names": {}, "next_cut_id": 2,
}
put("project", "demo-one-cut.screwsplit", json.dumps(base, indent=2))
two = json.loads(json.dumps(base))
two["source"] = {"path": "models/part.stl", "sha256": "00", "scale": 1.0, "repair": True}
two["cuts"].append({"id": 2, "target": "1b", "params": {
    "section": {"center_mm": [0, 0, 0], "normal": [0, 0, 1], "radius_mm": 5},
    "center_method": "k3m", "method": "paper", "voxel_resolution": 64,
    "connector": {"kind": "stud", "bolt_side": "m2", "handedness": "left"}, "collision": "swept"}})
two["names"] = {"1a": "head", "2s": "stud", "root": "model"}
two["next_cut_id"] = 3
put("project", "file-source-two-cuts-names.screwsplit", json.dumps(two))
put("project", "minimal.screwsplit", '{"version":1,"source":{"path":null,"sha256":"","scale":1}}')

# Section text
for name, text in [
    ("six-numbers", "85,45,5,1,0,0"),
    ("seven-numbers", "0,0,0,0,0,1,20"),
    ("spaces-negative", " -1.5, 2e1 ,3 ,0,-1,0.5 ,7.25"),
    ("zero-normal", "1,2,3,0,0,0"),
]:
    put("section", name + ".txt", text)
