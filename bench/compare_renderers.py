"""The renderer comparison behind scapekit.viz.render (issue #16): each candidate renders the same
100K-vertex scan (front view, orthographic, 1024², smooth shading from vertex normals, vertex
colours, three directional lights) and a 7° tilted square for the anti-aliasing check.

    python bench/compare_renderers.py                  # every candidate importable here
    python bench/compare_renderers.py --only scapekit numpy
    python bench/compare_renderers.py --python pyrender=/path/to/venv/bin/python   # pyrender pins PyOpenGL 3.1.0

Per candidate, in two fresh processes: CPU seconds per 1024² frame (the least of 3, after a
first frame), wall seconds, the edge's position error (RMS px, 0.29 = no anti-aliasing), the
SHA-256 of two renders in the process and whether the two processes agree; the installed size
of its Python packages. Candidates: ``scapekit`` (scapekit.viz.render: Numba, SSAA 3×3),
``numpy`` (the NumPy rasteriser that preceded it, supersampled 3×3 with the same shading),
``moderngl`` (headless EGL context, Mesa llvmpipe, MSAA 4), ``vtk`` (PyPI wheel, offscreen; it
falls back to EGL without X), ``pyrender`` (PyOpenGL over EGL). The OpenGL ones need Mesa's
libEGL + llvmpipe from the system (Debian: libegl1 libegl-mesa0 libgl1-mesa-dri), not PyPI.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

_SCAN = os.environ.get("COMPARE_SCAN", str(Path(tempfile.gettempdir()) / "scapekit-compare-scan100k.npz"))
EDGE_SIZE = 256
CANDIDATES = ("scapekit", "numpy", "moderngl", "vtk", "pyrender")
PACKAGES = {"scapekit": ["numba", "llvmlite"], "numpy": [], "moderngl": ["moderngl", "glcontext"],
            "vtk": ["vtk"], "pyrender": ["pyrender", "PyOpenGL", "pyglet", "freetype-py", "networkx", "imageio"]}


# ---------------------------------------------------------------- the common scene
SIZE = 1024
LIGHTS = np.array([[-0.45, 0.55, 0.70], [0.60, 0.15, 0.55], [0.0, 0.5, -0.85]])  # camera space: key, fill, rim
LIGHTS /= np.linalg.norm(LIGHTS, axis=1, keepdims=True)
INTENS = np.array([0.75, 0.35, 0.30])
AMBIENT = 0.22


def load():
    d = np.load(_SCAN)
    return d["vertices"], d["faces"].astype(np.int32), d["colors"][:, :3].astype(np.float32) / 255


def vertex_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], n)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def camera(V, size=SIZE, yaw=0.0):
    """(right, up, toward) rows and an ortho map to pixels: x_pix = (p@right - cx)*s + size/2."""
    c, s = np.cos(yaw), np.sin(yaw)
    toward = np.array([s, 0.0, c])
    right = np.cross([0.0, 1.0, 0.0], toward)
    up = np.array([0.0, 1.0, 0.0])
    lo, hi = V.min(0), V.max(0)
    extent = 1.2 * (hi[1] - lo[1])
    scale = size / extent
    cx = float(((lo + hi) / 2) @ right)
    cy = float((lo[1] + hi[1]) / 2)
    return np.stack([right, up, toward]), scale, cx, cy


def to_screen(V, cam, size):
    R, scale, cx, cy = cam
    p = V @ R.T
    x = (p[:, 0] - cx) * scale + size / 2
    y = (cy - p[:, 1]) * scale + size / 2
    return np.stack([x, y], 1), -p[:, 2]   # depth: smaller is nearer


def shade(normal_cam, base):
    """normal_cam (..., 3) in camera space (z toward viewer), base (..., 3) -> (..., 3) in [0,1]."""
    lam = np.clip(normal_cam @ LIGHTS.T, 0, None) @ INTENS
    return np.clip(base * (AMBIENT + lam)[..., None], 0, 1)


def quad(angle_deg=7.0):
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) @ R.T
    V = np.c_[sq, np.zeros(4)]
    # frame: two far points so the camera's bbox framing leaves margin
    V = np.vstack([V, [[-1.8, -1.8, -5], [1.8, 1.8, -5]]])
    F = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    C = np.zeros((6, 3), np.float32)
    return V, F, C


def exact_coverage(V, size):
    cam = camera(V, size)
    xy, _ = to_screen(V, cam, size)
    poly = xy[:4]
    n = 16
    g = (np.arange(size * n) + 0.5) / n
    X, Y = np.meshgrid(g, g)
    inside = np.ones_like(X, bool)
    for i in range(4):
        p, q = poly[i], poly[(i + 1) % 4]
        e = (q[0] - p[0]) * (Y - p[1]) - (q[1] - p[1]) * (X - p[0])
        inside &= e >= 0 if np.cross(poly[1] - poly[0], poly[2] - poly[0]) > 0 else e <= 0
    return inside.reshape(size, n, size, n).mean(axis=(1, 3))


def measure(img, V, linear_light=False):
    """Edge metrics of the tilted square; coverage read in the space the renderer blends in
    (linear light for scapekit, stored sRGB values for the others)."""
    grey = img[..., :3].astype(float).mean(axis=2) / 255.0
    if linear_light:
        grey = np.where(grey <= 0.04045, grey / 12.92, ((grey + 0.055) / 1.055) ** 2.4)
    inner = grey[EDGE_SIZE // 2, EDGE_SIZE // 2]
    cov = np.clip((1.0 - grey) / (1.0 - inner), 0, 1)
    ref = exact_coverage(V, EDGE_SIZE)
    band = (ref > 0.02) & (ref < 0.98)
    # left edge of the square, rows in its middle third: sub-pixel edge position per row
    rows = range(EDGE_SIZE // 3, 2 * EDGE_SIZE // 3)
    cols = slice(0, EDGE_SIZE // 2)
    pos = np.array([EDGE_SIZE // 2 - cov[r, cols].sum() for r in rows])
    ref_pos = np.array([EDGE_SIZE // 2 - ref[r, cols].sum() for r in rows])
    err = pos - ref_pos
    return {"edge_rms_px": float(np.sqrt(np.mean((err - err.mean()) ** 2))),
            "coverage_max_err": float(np.abs(cov - ref)[band].max()),
            "coverage_rms_err": float(np.sqrt(np.mean((cov - ref)[band] ** 2))),
            "grey_levels_on_edge": int(len(np.unique(np.round(cov[band] * 255))))}


# ---------------------------------------------------------------- moderngl
VS = """
#version 330
uniform mat4 mvp; uniform mat3 rot;
in vec3 in_pos; in vec3 in_nrm; in vec3 in_col;
out vec3 v_nrm; out vec3 v_col;
void main() { gl_Position = mvp * vec4(in_pos, 1.0); v_nrm = rot * in_nrm; v_col = in_col; }
"""
FS = """
#version 330
uniform vec3 L[3]; uniform float I[3]; uniform float amb;
in vec3 v_nrm; in vec3 v_col; out vec4 f;
void main() {
  vec3 n = normalize(v_nrm); if (n.z < 0.0) n = -n;
  float light = amb;
  for (int k = 0; k < 3; k++) light += I[k] * max(dot(n, L[k]), 0.0);
  f = vec4(clamp(v_col * light, 0.0, 1.0), 1.0);
}
"""


def moderngl_setup(V, F, C, size, samples, backend="egl"):
    import moderngl
    ctx = moderngl.create_standalone_context(backend=backend)
    prog = ctx.program(vertex_shader=VS, fragment_shader=FS)
    N = vertex_normals(V, F)
    vbo = ctx.buffer(np.hstack([V, N, C]).astype("f4").tobytes())
    ibo = ctx.buffer(F.astype("i4").tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f", "in_pos", "in_nrm", "in_col")], ibo)
    ms = ctx.framebuffer(color_attachments=[ctx.renderbuffer((size, size), 4, samples=samples)],
                         depth_attachment=ctx.depth_renderbuffer((size, size), samples=samples))
    plain = ctx.simple_framebuffer((size, size))
    prog["L"].value = [tuple(l) for l in LIGHTS]
    prog["I"].value = tuple(INTENS)
    prog["amb"].value = AMBIENT
    return ctx, prog, vao, ms, plain


def moderngl_render(state, V, size, yaw=0.0):
    import moderngl
    ctx, prog, vao, ms, plain = state
    R, scale, cx, cy = camera(V, size, yaw)
    # clip = ((p@R - c) * scale) / (size/2), y up in GL; depth from -toward
    m = np.zeros((4, 4))
    m[0, :3] = R[0] * scale / (size / 2); m[0, 3] = -cx * scale / (size / 2)
    m[1, :3] = R[1] * scale / (size / 2); m[1, 3] = -cy * scale / (size / 2)
    m[2, :3] = -R[2] / 2.0; m[3, 3] = 1.0
    prog["mvp"].write(m.T.astype("f4").tobytes())
    prog["rot"].write(R.T.astype("f4").tobytes())  # column-major: rot * n = R @ n
    ms.use(); ctx.enable(moderngl.DEPTH_TEST); ctx.clear(1.0, 1.0, 1.0, 1.0)
    vao.render()
    ctx.copy_framebuffer(plain, ms)
    img = np.frombuffer(plain.read(components=3), np.uint8).reshape(size, size, 3)[::-1]
    return img


# ---------------------------------------------------------------- vtk
def vtk_setup(V, F, C, size, samples):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    pts = vtk.vtkPoints(); pts.SetData(numpy_to_vtk(V.astype(np.float64), deep=True))
    cells = vtk.vtkCellArray()
    offs = np.arange(0, 3 * len(F) + 1, 3, dtype=np.int64)
    cells.SetData(numpy_to_vtkIdTypeArray(offs, deep=True), numpy_to_vtkIdTypeArray(F.astype(np.int64).ravel(), deep=True))
    poly = vtk.vtkPolyData(); poly.SetPoints(pts); poly.SetPolys(cells)
    N = vertex_normals(V, F)
    poly.GetPointData().SetNormals(numpy_to_vtk(N, deep=True))
    col = numpy_to_vtk((C * 255).round().astype(np.uint8), deep=True); col.SetName("rgb")
    poly.GetPointData().SetScalars(col)
    mapper = vtk.vtkPolyDataMapper(); mapper.SetInputData(poly); mapper.SetColorModeToDirectScalars()
    actor = vtk.vtkActor(); actor.SetMapper(mapper)
    actor.GetProperty().SetInterpolationToPhong()
    ren = vtk.vtkRenderer(); ren.AddActor(actor); ren.SetBackground(1, 1, 1)
    ren.AutomaticLightCreationOff()
    for l, i in zip(LIGHTS, INTENS):
        light = vtk.vtkLight(); light.SetLightTypeToCameraLight(); light.SetPosition(*l); light.SetFocalPoint(0, 0, 0)
        light.SetIntensity(float(i)); ren.AddLight(light)
    actor.GetProperty().SetAmbient(AMBIENT); actor.GetProperty().SetDiffuse(1.0)
    win = vtk.vtkRenderWindow(); win.SetOffScreenRendering(1); win.AddRenderer(ren); win.SetSize(size, size)
    win.SetMultiSamples(samples)
    return vtk, win, ren


def vtk_render(state, V, size, yaw=0.0):
    vtk, win, ren = state
    R, scale, cx, cy = camera(V, size, yaw)
    cam = ren.GetActiveCamera(); cam.ParallelProjectionOn()
    centre = cx * R[0] + cy * R[1]
    cam.SetFocalPoint(*centre); cam.SetPosition(*(centre + 5 * R[2])); cam.SetViewUp(0, 1, 0)
    cam.SetParallelScale(size / scale / 2); cam.SetClippingRange(0.1, 10)
    win.Render()
    w2i = vtk.vtkWindowToImageFilter(); w2i.SetInput(win); w2i.ReadFrontBufferOff(); w2i.Update()
    from vtk.util.numpy_support import vtk_to_numpy
    img = vtk_to_numpy(w2i.GetOutput().GetPointData().GetScalars()).reshape(size, size, -1)[::-1, :, :3]
    return np.ascontiguousarray(img)


# ---------------------------------------------------------------- pyrender
def pyrender_setup(V, F, C, size, samples):
    import pyrender
    import trimesh
    mesh = trimesh.Trimesh(V, F, vertex_colors=(C * 255).round().astype(np.uint8), vertex_normals=vertex_normals(V, F), process=False)
    sc = pyrender.Scene(bg_color=[1.0, 1.0, 1.0, 1.0], ambient_light=[AMBIENT] * 3)
    sc.add(pyrender.Mesh.from_trimesh(mesh, smooth=True))
    r = pyrender.OffscreenRenderer(size, size)
    return pyrender, sc, r


def pyrender_render(state, V, size, yaw=0.0):
    pyrender, sc, r = state
    R, scale, cx, cy = camera(V, size, yaw)
    for n in list(sc.camera_nodes) + list(sc.light_nodes):
        sc.remove_node(n)
    half = size / scale / 2
    pose = np.eye(4); pose[:3, :3] = R.T; pose[:3, 3] = cx * R[0] + cy * R[1] + 5 * R[2]
    sc.add(pyrender.OrthographicCamera(xmag=half, ymag=half, znear=0.1, zfar=10), pose=pose)
    for l, i in zip(LIGHTS, INTENS):
        z = R.T @ l; x = np.cross([0, 1, 0], z); x /= np.linalg.norm(x); y = np.cross(z, x)
        lp = np.eye(4); lp[:3, :3] = np.stack([x, y, z], 1)
        sc.add(pyrender.DirectionalLight(color=np.ones(3), intensity=float(i) * 3.14), pose=lp)
    color, _ = r.render(sc)
    return color[..., :3]


# ---------------------------------------------------------------- numpy
def numpy_rasterise(P, depth, faces, size):
    H, W = size
    tri = P[faces]
    lo = np.floor(tri.min(axis=1) - 0.5).astype(np.int64) + 1  # first sample centre >= min
    lo = np.ceil(tri.min(axis=1) - 0.5).astype(np.int64)
    extent = np.floor(tri.max(axis=1) - 0.5).astype(np.int64) - lo + 1
    span = np.maximum(extent.max(axis=1), 0)
    keep = ([], [], [], [], [])
    window = 1
    remaining = span > 0
    while remaining.any():
        group = np.flatnonzero(remaining & (span <= window))
        remaining[group] = False
        step = max(1, 2_000_000 // (window * window))
        dx, dy = np.meshgrid(np.arange(window), np.arange(window))
        for start in range(0, len(group), step):
            g = group[start:start + step]
            px = lo[g, 0, None] + dx.ravel()[None]
            py = lo[g, 1, None] + dy.ravel()[None]
            cx, cy = px + 0.5, py + 0.5
            a, b, c = tri[g, 0], tri[g, 1], tri[g, 2]
            area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
            ok = area != 0
            area = np.where(ok, area, 1.0)

            def edge(p, q):
                return ((q[:, 0, None] - p[:, 0, None]) * (cy - p[:, 1, None])
                        - (q[:, 1, None] - p[:, 1, None]) * (cx - p[:, 0, None])) / area[:, None]
            w0, w1 = edge(b, c), edge(c, a)
            w2 = 1.0 - w0 - w1
            inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & ok[:, None]
            inside &= (px >= 0) & (px < W) & (py >= 0) & (py < H)
            z = w0 * depth[faces[g, 0], None] + w1 * depth[faces[g, 1], None] + w2 * depth[faces[g, 2], None]
            k, j = np.nonzero(inside)
            keep[0].append(py[k, j] * W + px[k, j]); keep[1].append(z[k, j]); keep[2].append(g[k])
            keep[3].append(w1[k, j]); keep[4].append(w2[k, j])
        window *= 2
    pix, z, face, w1, w2 = (np.concatenate(k) for k in keep)
    order = np.lexsort((z, pix))
    pix, face, w1, w2 = pix[order], face[order], w1[order], w2[order]
    first = np.ones(len(pix), bool)
    first[1:] = pix[1:] != pix[:-1]
    return pix[first], face[first], w1[first], w2[first]


def numpy_render(V, F, C, size=1024, ss=3, yaw=0.0, N=None):
    S = size * ss
    cam = camera(V, S, yaw)
    xy, depth = to_screen(V, cam, S)
    if N is None:
        N = vertex_normals(V, F)
    Ncam = N @ cam[0].T
    pix, face, w1, w2 = numpy_rasterise(xy, depth, F, (S, S))
    w0 = 1 - w1 - w2
    f = F[face]
    n = w0[:, None] * Ncam[f[:, 0]] + w1[:, None] * Ncam[f[:, 1]] + w2[:, None] * Ncam[f[:, 2]]
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    n *= np.where(n[:, 2:] < 0, -1, 1)
    col = w0[:, None] * C[f[:, 0]] + w1[:, None] * C[f[:, 1]] + w2[:, None] * C[f[:, 2]]
    samples = np.ones((S * S, 3))
    samples[pix] = shade(n, col)
    img = samples.reshape(size, ss, size, ss, 3).mean(axis=(1, 3))
    return np.round(img * 255).astype(np.uint8)


# ---------------------------------------------------------------- scapekit
def scapekit_image(V, F, C, size):
    from scapekit.viz.render import Camera, Renderer

    lo, hi = V.min(0), V.max(0)
    extent = 1.2 * (hi[1] - lo[1])
    cam = Camera.framing("front", centre=(lo + hi) / 2, extent=extent,
                         floor=(lo[1] + hi[1]) / 2 - 0.46 * extent, size=size, margin=0.04)
    return Renderer(F, look="scan", vertex_colors=(np.asarray(C) * 255).round().astype(np.uint8),
                    n_verts=len(V)).image(V, cam)


def drawer(name):
    """A function (V, F, C, size) -> image; the OpenGL candidates keep their context and uploaded
    mesh between calls on the same mesh (as a turntable would), so frames time the drawing."""
    if name == "scapekit":
        return scapekit_image
    if name == "numpy":
        return lambda V, F, C, size: numpy_render(V, F, C, size, 3)
    if name == "pyrender":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    setup, render = {"moderngl": (moderngl_setup, moderngl_render), "vtk": (vtk_setup, vtk_render),
                     "pyrender": (pyrender_setup, pyrender_render)}[name]
    states = {}

    def draw(V, F, C, size):
        key = (id(V), size)
        if key not in states:
            states[key] = setup(V, F, C, size, 4)
        return render(states[key], V, size)
    return draw


def one(name, size):
    """Measure one candidate in this process; print one JSON line."""
    draw = drawer(name)
    Vq, Fq, Cq = quad()
    out = {"candidate": name, **measure(np.ascontiguousarray(draw(Vq, Fq, Cq, EDGE_SIZE))[..., :3], Vq,
                                        linear_light=name == "scapekit")}
    V, F, C = load()
    t = time.perf_counter()
    draw(V, F, C, size)
    out["first_frame_s"] = round(time.perf_counter() - t, 2)
    cpu, wall, shas = [], [], []
    for _ in range(3):
        c, t = time.process_time(), time.perf_counter()
        img = np.ascontiguousarray(draw(V, F, C, size)[..., :3])
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - t)
        shas.append(hashlib.sha256(img.tobytes()).hexdigest()[:16])
    # the timed frames include each candidate's per-frame set-up (context, upload) for the GL ones
    out.update(cpu_s_per_frame=round(min(cpu), 3), wall_s_per_frame=round(min(wall), 3),
               deterministic_in_process=len(set(shas)) == 1, sha=shas[0],
               load_average=round(os.getloadavg()[0], 1))
    print(json.dumps(out))


def installed_mb(python, packages):
    code = ("import importlib.metadata as m, json, sys\n"
            "t = 0\n"
            "for p in sys.argv[1:]:\n"
            "    try: t += sum((f.size or 0) for f in m.distribution(p).files or [])\n"
            "    except m.PackageNotFoundError: pass\n"
            "print(t / 2**20)")
    out = subprocess.run([python, "-c", code, *packages], capture_output=True, text=True)
    return round(float(out.stdout or 0), 1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=list(CANDIDATES))
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--python", action="append", default=[], metavar="NAME=PATH",
                    help="run a candidate with another interpreter")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        return one(args.one, args.size)
    if not Path(_SCAN).exists():
        from scapekit.demo import _clothing_colours
        from scapekit.synthetic import make_synthetic_scan

        syn = make_synthetic_scan(1016, target_verts=100_000, yaw=0.0)
        v = syn.to_model_frame()
        Path(_SCAN).parent.mkdir(parents=True, exist_ok=True)
        np.savez(_SCAN, vertices=v, faces=syn.faces, colors=_clothing_colours(v))
    pythons = dict(p.split("=", 1) for p in args.python)
    rows = []
    for name in args.only:
        python = pythons.get(name, sys.executable)
        runs = []
        for _ in range(2):
            r = subprocess.run([python, __file__, "--one", name, "--size", str(args.size)], capture_output=True,
                               text=True, env={**os.environ, "COMPARE_SCAN": _SCAN})
            if r.returncode:
                runs = None
                print(f"{name}: not measured ({(r.stderr.strip().splitlines() or ['failed'])[-1]})")
                break
            runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
        if not runs:
            continue
        row = {**runs[0], "cpu_s_per_frame": min(x["cpu_s_per_frame"] for x in runs),
               "wall_s_per_frame": min(x["wall_s_per_frame"] for x in runs),
               "same_bytes_two_processes": runs[0]["sha"] == runs[1]["sha"],
               "python_packages_mb": installed_mb(python, PACKAGES[name])}
        rows.append(row)
        print(json.dumps(row))
    print(f"\n{'candidate':10s} {'packages MB':>11s} {'CPU s/frame':>11s} {'wall s':>7s} {'edge RMS px':>11s} "
          f"{'deterministic':>13s}")
    for r in rows:
        det = r["deterministic_in_process"] and r["same_bytes_two_processes"]
        print(f"{r['candidate']:10s} {r['python_packages_mb']:11.1f} {r['cpu_s_per_frame']:11.3f} "
              f"{r['wall_s_per_frame']:7.2f} {r['edge_rms_px']:11.3f} {str(det):>13s}")
    print(f"({args.size}² frames of a {100_000:,}-vertex scan; 1-minute load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores)")


if __name__ == "__main__":
    raise SystemExit(main())
