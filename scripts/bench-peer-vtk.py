"""VTK's depth peeling against `diaphane bench render`, case by case in one run.

Run by `scripts/bench-peer-vtk.sh`. Each OBJ is read by VTK's own reader, given smooth
vertex normals (vtkPolyDataNormals, as Diaphane interpolates vertex normals) and shown
as `bench render`'s scene shows it (renderer/src/camera.rs): orthographic, the bounding
sphere (bounds' centre, farthest vertex) fitted to the shorter side, yaw 30 and pitch
15 degrees, clip planes 1 % outside the sphere, opacity 0.5 on every surface, no
back-face culling, up to 64 peels with an occlusion ratio of 0 (every layer), and
Diaphane's default lighting (Blinn-Phong, one light; see `case`), so that both compute
the same shading per fragment. One VTK frame is Render() plus reading the RGBA
composite back; one Diaphane frame is `bench render`'s total (the composite read back).

For each model and size the two alternate for `--rounds` rounds (each a median of
`--repeat` frames), and each side's figure is the median of its rounds: this machine's
speed drifts by a quarter within a minute, and alternating lets the drift touch both
alike. Prints a markdown table and writes every figure as JSON.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import vtk


def bounding_sphere(poly):
    xmin, xmax, ymin, ymax, zmin, zmax = poly.GetBounds()
    c = ((xmin + xmax) / 2, (ymin + ymax) / 2, (zmin + zmax) / 2)
    pts = poly.GetPoints()
    r2 = 0.0
    for i in range(pts.GetNumberOfPoints()):
        p = pts.GetPoint(i)
        r2 = max(r2, sum((p[k] - c[k]) ** 2 for k in range(3)))
    return c, math.sqrt(r2)


def case(path, size, repeat, png_dir):
    reader = vtk.vtkOBJReader()
    reader.SetFileName(path)
    reader.Update()
    normals = vtk.vtkPolyDataNormals()
    normals.SetInputConnection(reader.GetOutputPort())
    normals.SplittingOff()
    normals.ConsistencyOff()
    normals.Update()
    poly = normals.GetOutput()
    centre, radius = bounding_sphere(poly)
    mapper = vtk.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.ScalarVisibilityOff()
    actor = vtk.vtkActor()
    actor.SetMapper(mapper)
    prop = actor.GetProperty()
    prop.SetOpacity(0.5)
    prop.BackfaceCullingOff()
    prop.SetColor(0.8, 0.8, 0.8)
    # Diaphane's default shading (renderer/src/spec/): Blinn-Phong with ambient 0.25,
    # diffuse 0.75, specular 0.2, shininess 32, two-sided, one white light from
    # (-0.4, 0.6, 1) in view space, so that both compute the same lighting per fragment.
    prop.SetAmbientColor(0.8, 0.8, 0.8)
    prop.SetAmbient(0.25)
    prop.SetDiffuse(0.75)
    prop.SetSpecular(0.2)
    prop.SetSpecularColor(1, 1, 1)
    prop.SetSpecularPower(32)

    ren = vtk.vtkRenderer()
    ren.AddActor(actor)
    ren.SetBackground(1, 1, 1)
    ren.TwoSidedLightingOn()
    light = vtk.vtkLight()
    light.SetLightTypeToCameraLight()
    light.SetPositional(False)
    light.SetPosition(-0.4, 0.6, 1.0)
    light.SetFocalPoint(0, 0, 0)
    light.SetColor(1, 1, 1)
    light.SetIntensity(1.0)
    ren.AutomaticLightCreationOff()
    ren.AddLight(light)
    ren.SetUseDepthPeeling(1)
    ren.SetMaximumNumberOfPeels(64)
    ren.SetOcclusionRatio(0.0)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(size, size)
    win.SetAlphaBitPlanes(1)
    win.SetMultiSamples(0)
    win.AddRenderer(ren)

    yaw, pitch = math.radians(30), math.radians(15)
    direction = (math.cos(pitch) * math.sin(yaw), math.sin(pitch), math.cos(pitch) * math.cos(yaw))
    up = (-math.sin(pitch) * math.sin(yaw), math.cos(pitch), -math.sin(pitch) * math.cos(yaw))
    cam = ren.GetActiveCamera()
    cam.ParallelProjectionOn()
    cam.SetFocalPoint(*centre)
    cam.SetPosition(*(centre[k] + 3 * radius * direction[k] for k in range(3)))
    cam.SetViewUp(*up)
    cam.SetParallelScale(radius)
    cam.SetClippingRange(2 * radius * 0.99, 4 * radius * 1.01)

    pixels = vtk.vtkUnsignedCharArray()

    def frame():
        win.Render()
        win.GetRGBACharPixelData(0, 0, size - 1, size - 1, 0, pixels)

    start = time.perf_counter()
    frame()
    cold_ms = (time.perf_counter() - start) * 1e3
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        frame()
        times.append((time.perf_counter() - start) * 1e3)
    raw = bytes(memoryview(pixels))
    covered = sum(1 for i in range(0, len(raw), 4) if raw[i : i + 3] != b"\xff\xff\xff")
    if png_dir:
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(win)
        w2i.ReadFrontBufferOff()
        w2i.Update()
        png = vtk.vtkPNGWriter()
        stem = os.path.splitext(os.path.basename(path))[0]
        png.SetFileName(os.path.join(png_dir, f"vtk-{stem}-{size}.png"))
        png.SetInputConnection(w2i.GetOutputPort())
        png.Write()
    info = win.ReportCapabilities() or ""
    renderer_line = next((l for l in info.splitlines() if "OpenGL renderer string" in l), "").split(":", 1)[-1].strip()
    peeling = "dual depth peeling" if ren.GetLastRenderingUsedDepthPeeling() else "no depth peeling (fell back)"
    return {
        "model": path,
        "triangles": poly.GetNumberOfPolys(),
        "size": size,
        "ms": statistics.median(times),
        "min_ms": min(times),
        "cold_ms": cold_ms,
        "covered_pixels": covered,
        "vtk": vtk.vtkVersion.GetVTKVersion(),
        "window": win.GetClassName(),
        "gl_renderer": renderer_line,
        "peeling": peeling,
    }


def diaphane_case(binary, path, size, repeat):
    """`bench render` of one model and size on the fragment-list strategy (its one-pass
    path for this scene), read from its JSON."""
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "case.json")
        subprocess.run(
            [binary, "bench", "render", "--models", path, "--sizes", str(size), "--repeat", str(repeat),
             "--strategies", "fragment-list", "--json", out],
            check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        with open(out) as f:
            return json.load(f)[0]


def adapter(binary):
    out = subprocess.run([binary, "adapters"], check=True, capture_output=True, text=True).stdout
    return out.strip().splitlines()[0].split("\t")[0] if out.strip() else "?"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True, help="the diaphane executable")
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--sizes", nargs="+", type=int, default=[512, 1024])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3, help="alternations of the two per case")
    ap.add_argument("--png-dir")
    ap.add_argument("--json", help="write every case here")
    ap.add_argument("--command", default="scripts/bench-peer-vtk.sh")
    a = ap.parse_args()
    rows = []
    for path in a.models:
        for size in a.sizes:
            ours_rounds, peer_rounds = [], []
            for _ in range(max(1, a.rounds)):
                ours_rounds.append(diaphane_case(a.bin, path, size, a.repeat))
                peer_rounds.append(case(path, size, a.repeat, a.png_dir))
            ours = dict(ours_rounds[-1], total_ms=statistics.median(r["total_ms"] for r in ours_rounds),
                        round_ms=[r["total_ms"] for r in ours_rounds])
            peer = dict(peer_rounds[-1], ms=statistics.median(r["ms"] for r in peer_rounds),
                        round_ms=[r["ms"] for r in peer_rounds])
            rows.append({"diaphane": ours, "vtk": peer, "ratio": peer["ms"] / ours["total_ms"]})
            rounds = lambda v: ", ".join(f"{x:.1f}" for x in v)
            print(f"{path} {size}²: VTK {rounds(peer['round_ms'])} ms; Diaphane {rounds(ours['round_ms'])} ms",
                  file=sys.stderr)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=2)
    v = rows[0]["vtk"]
    print(f"VTK {v['vtk']} {v['peeling']} through {v['window']} on {v['gl_renderer']}; "
          f"Diaphane on {adapter(a.bin)}. {os.cpu_count()} logical CPUs. Each figure: the median of "
          f"{a.rounds} rounds, each the median of {a.repeat} frames, the two alternating round by round. "
          f"Command: `{a.command}`.\n")
    print("| model | triangles | size | VTK ms | Diaphane ms | path | geometry passes | layers | VTK ÷ Diaphane |")
    print("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    for r in rows:
        d, v = r["diaphane"], r["vtk"]
        stem = os.path.splitext(os.path.basename(d["model"]))[0]
        path = d["path"] + (f", {d['slots']} slots" if d.get("slots") else ", lists" if "slots" in d else "")
        print(f"| {stem} | {d['triangles']} | {d['size']}² | {v['ms']:.1f} | {d['total_ms']:.1f} | {path} | "
              f"{d['geometry_passes']} | {d['layers']} | {r['ratio']:.2f}× |")


if __name__ == "__main__":
    sys.exit(main())
