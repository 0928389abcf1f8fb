"""Rasterizer benchmark: ours (pure PyTorch) vs moderngl on an EGL context (Mesa llvmpipe on a CPU).

Scenes: BODY (a posed SMPL-X mannequin, 20908 faces; a procedural closed body-sized mesh of about the
same size until ``trumans_vision.body`` is available), ROOM (a 5 x 5 x 3 m box room seen from inside
plus 20 furniture boxes), BODY+ROOM; at 648x484 (TRUMANS video) and 1920x1080. Both renderers do the
same work per frame: world-space vertices in, camera transform, depth + face id + barycentrics out
(moderngl: float render targets read back to host memory). Prints the median ms per frame after warm-up.

With ``--compile`` also our rasterizer through ``torch.compile`` (``rasterize(..., compiled=True)``: the same
fragments bit for bit, checked here), timed after its first call; the compile time (the first call of each
scene, cold or from inductor's on-disk cache) is printed separately.

    python bench/raster.py [--frames 20] [--threads 2] [--device cpu|cuda] [--no-peer] [--compile]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np
import torch

from trumans_vision.cameras import intrinsics_from_fov, look_at
from trumans_vision.renderers import rasterize

SIZES = [(484, 648), (1080, 1920)]


# -------------------------------------------------------------------------------------------- scenes
def _box(center, size, inward=False):
    c, s = np.asarray(center, np.float64), np.asarray(size, np.float64) / 2
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64) * s + c
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = np.array([t for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))], np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = v[f].mean(1) - c
    flip = ((n * out).sum(1) < 0) != inward
    f[flip] = f[flip][:, [0, 2, 1]]
    return v, f


def room_scene(seed: int = 0):
    """Inward-facing 5 x 5 x 3 m room (floor at y = 0) and 20 furniture boxes, world y-up."""
    g = np.random.default_rng(seed)
    parts = [_box((0.0, 1.5, 0.0), (5.0, 3.0, 5.0), inward=True)]
    for _ in range(20):
        size = g.uniform([0.3, 0.3, 0.3], [1.2, 1.4, 1.0])
        pos = g.uniform([-2.0, 0.0, -2.0], [2.0, 0.0, 2.0]) + np.array([0.0, size[1] / 2, 0.0])
        parts.append(_box(pos, size))
    return _merge(parts)


def _merge(parts):
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs).astype(np.float32), np.concatenate(fs)


def body_scene():
    """A posed SMPL-X mannequin standing at the room centre, or a procedural stand-in; returns v, f, name."""
    try:
        from trumans_vision.body import BodyModel

        bm = BodyModel("smplx")
        g = torch.Generator().manual_seed(0)
        params = {"body_pose": 0.3 * torch.randn(1, 63, generator=g), "transl": torch.tensor([[0.0, 1.0, 0.0]])}
        out = bm(params)
        v = out.vertices[0].detach().cpu().numpy()
        v = v - np.array([0.0, v[:, 1].min(), 0.0], np.float32)
        return v.astype(np.float32), bm.faces.cpu().numpy().astype(np.int64), "SMPL-X mannequin"
    except Exception:  # noqa: BLE001 - the body package may not exist yet
        pass
    rings, seg = 105, 100                       # closed UV surface: 10402 vertices, 20800 faces
    t = np.linspace(0, math.pi, rings + 1)[1:-1]
    p = np.linspace(0, 2 * math.pi, seg + 1)[:-1]
    tt, pp = np.meshgrid(t, p, indexing="ij")
    y = 0.85 * np.cos(tt)
    r = (0.18 + 0.04 * np.sin(7 * tt) + 0.02 * np.cos(3 * pp)) * np.sin(tt)
    v = np.stack([r * np.cos(pp), y, 0.7 * r * np.sin(pp)], -1).reshape(-1, 3)
    v = np.concatenate([[[0.0, 0.85, 0.0]], v, [[0.0, -0.85, 0.0]]])
    f = [[0, 1 + (j + 1) % seg, 1 + j] for j in range(seg)]
    for i in range(rings - 2):
        for j in range(seg):
            a, b = 1 + i * seg + j, 1 + i * seg + (j + 1) % seg
            f += [[a, b, a + seg], [b, b + seg, a + seg]]
    last, base = len(v) - 1, 1 + (rings - 2) * seg
    f += [[base + j, base + (j + 1) % seg, last] for j in range(seg)]
    v = v + np.array([0.0, 0.85, 0.0])
    return v.astype(np.float32), np.asarray(f, np.int64), "procedural body-sized mesh"


def camera(height, width):
    K = torch.as_tensor(intrinsics_from_fov(60.0, width, height), dtype=torch.float32)
    w2c = torch.as_tensor(look_at((1.8, 1.6, 2.2), (0.0, 0.9, 0.0)), dtype=torch.float32)
    return K, w2c


# --------------------------------------------------------------------------------------------- ours
def bench_ours(v_world, faces, K, w2c, size, frames, device, reuse, compiled=False):
    vw = torch.from_numpy(v_world).to(device)
    f = torch.from_numpy(faces).to(device)
    K, w2c = K.to(device), w2c.to(device)
    R, t = w2c[:3, :3], w2c[:3, 3]
    out = rasterize(vw @ R.T + t, f, K, size) if reuse and not compiled else None

    def frame():
        frags = rasterize(vw @ R.T + t, f, K, size, out=out, compiled=compiled)
        if device.type == "cuda":
            torch.cuda.synchronize()
        return frags

    for _ in range(3):
        frags = frame()
    return _timed(frame, frames), frags


def _timed(frame, frames):
    """Median wall ms and median process CPU ms (all threads) per frame."""
    ts, cs = [], []
    for _ in range(frames):
        a, c = time.perf_counter(), time.process_time()
        frame()
        ts.append(time.perf_counter() - a)
        cs.append(time.process_time() - c)
    return statistics.median(ts) * 1e3, statistics.median(cs) * 1e3


# ------------------------------------------------------------------------------------------- moderngl
_VS = """
#version 330
uniform mat4 w2c; uniform mat4 proj;
in vec3 in_pos; out float v_z;
void main() { vec4 pc = w2c * vec4(in_pos, 1.0); v_z = pc.z; gl_Position = proj * pc; }
"""
_GS = """
#version 330
layout(triangles) in; layout(triangle_strip, max_vertices = 3) out;
in float v_z[]; out float g_z; out vec3 g_bary; flat out int g_face;
void main() {
  for (int i = 0; i < 3; i++) {
    gl_Position = gl_in[i].gl_Position; g_z = v_z[i]; g_face = gl_PrimitiveIDIn;
    g_bary = vec3(i == 0, i == 1, i == 2); EmitVertex();
  }
  EndPrimitive();
}
"""
_FS = """
#version 330
in float g_z; in vec3 g_bary; flat in int g_face;
layout(location = 0) out vec4 out_bz; layout(location = 1) out float out_face;
void main() { out_bz = vec4(g_bary, g_z); out_face = float(g_face); }
"""


def _gl_projection(K, height, width, near=0.01, far=100.0):
    """OpenCV camera coordinates straight to clip space; NDC y = 2 v / H - 1 so read-back row 0 is v = 0."""
    fx, fy, cx, cy = (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    P = np.zeros((4, 4), np.float32)
    P[0, 0], P[0, 2] = 2 * fx / width, 2 * cx / width - 1
    P[1, 1], P[1, 2] = 2 * fy / height, 2 * cy / height - 1
    P[2, 2], P[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


class Peer:
    def __init__(self):
        import moderngl

        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.renderer = self.ctx.info.get("GL_RENDERER", "?")
        self.prog = self.ctx.program(vertex_shader=_VS, geometry_shader=_GS, fragment_shader=_FS)

    def bench(self, v_world, faces, K, w2c, size, frames, reuse):
        ctx, (height, width) = self.ctx, size
        vbo = ctx.buffer(reserve=v_world.nbytes)
        ibo = ctx.buffer(faces.astype(np.int32).tobytes())
        vao = ctx.vertex_array(self.prog, [(vbo, "3f", "in_pos")], index_buffer=ibo, index_element_size=4)
        tex_bz = ctx.texture((width, height), 4, dtype="f4")
        tex_face = ctx.texture((width, height), 1, dtype="f4")
        depth_rb = ctx.depth_renderbuffer((width, height))
        fbo = ctx.framebuffer(color_attachments=[tex_bz, tex_face], depth_attachment=depth_rb)
        self.prog["w2c"].write(np.ascontiguousarray(w2c.numpy().T, np.float32).tobytes())
        self.prog["proj"].write(np.ascontiguousarray(_gl_projection(K, height, width).T).tobytes())
        ctx.enable(ctx.DEPTH_TEST)

        bz_buf = np.empty((height, width, 4), np.float32)
        face_buf = np.empty((height, width), np.float32)

        def frame():
            vbo.write(v_world.tobytes())
            fbo.use()
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            vao.render()
            if reuse:
                fbo.read_into(bz_buf, components=4, attachment=0, dtype="f4")
                fbo.read_into(face_buf, components=1, attachment=1, dtype="f4")
                return bz_buf, face_buf
            bz = np.frombuffer(fbo.read(components=4, attachment=0, dtype="f4"), np.float32)
            face = np.frombuffer(fbo.read(components=1, attachment=1, dtype="f4"), np.float32)
            return bz.reshape(height, width, 4), face.reshape(height, width)

        for _ in range(3):
            out = frame()
        timing = _timed(frame, frames)
        for obj in (vao, vbo, ibo, fbo, tex_bz, tex_face, depth_rb):
            obj.release()
        return timing, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--no-peer", action="store_true")
    ap.add_argument("--check", action="store_true", help="also compare our depth with the peer's")
    ap.add_argument("--no-reuse", action="store_true",
                    help="allocate outputs every frame (default: both renderers read into preallocated buffers)")
    ap.add_argument("--compile", action="store_true", help="also our rasterizer through torch.compile")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    bv, bf, body_name = body_scene()
    rv, rf = room_scene()
    scenes = {"BODY": (bv, bf), "ROOM": (rv, rf), "BODY+ROOM": _merge([(bv, bf), (rv, rf)])}
    if args.compile:
        # before the EGL context: importing torch._dynamo (and triton's bundled LLVM) after Mesa's llvmpipe
        # has loaded its LLVM segfaults
        from trumans_vision.renderers import compiling

        a = time.perf_counter()
        if not compiling.available(device):
            print(f"--compile: torch.compile unavailable ({compiling.disabled_reason()}); compiled = eager below")
        print(f"torch.compile probe (import dynamo/inductor, one tiny kernel): {time.perf_counter() - a:.1f} s")
    peer = None
    if not args.no_peer:
        try:
            peer = Peer()
        except Exception as e:  # noqa: BLE001 - any EGL failure means: no peer on this machine
            print(f"moderngl/EGL peer skipped: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, device {device}, BODY = {body_name} "
          f"({len(bf)} faces), peer = {peer.renderer if peer else 'none'}, load average {load:.1f} on "
          f"{os.cpu_count()} CPUs")
    print("median ms per frame: wall (cpu = process CPU time over all threads); outputs "
          + ("allocated per frame" if args.no_reuse else "read into preallocated buffers"))
    head = f"{'scene':<10} {'size':>10} {'faces':>7} {'ours ms':>16} {'moderngl ms':>16} {'ratio':>7}"
    if args.compile:
        head += f" {'compiled ms':>16} {'ratio':>7} {'compile s':>9}"
    print(head)
    for name, (v, f) in scenes.items():
        for size in SIZES:
            K, w2c = camera(*size)
            (ours, ours_cpu), frags = bench_ours(v, f, K, w2c, size, args.frames, device, not args.no_reuse)
            ostr = f"{ours:7.1f} ({ours_cpu:6.1f})"
            cstr = ""
            if args.compile:
                a = time.perf_counter()
                first = rasterize(torch.from_numpy(v).to(device) @ w2c[:3, :3].T.to(device) + w2c[:3, 3].to(device),
                                  torch.from_numpy(f).to(device), K.to(device), size, compiled=True)
                compile_s = time.perf_counter() - a
                (comp, comp_cpu), cfr = bench_ours(v, f, K, w2c, size, args.frames, device, False, compiled=True)
                same = all(torch.equal(getattr(frags, k), getattr(cfr, k)) and torch.equal(getattr(first, k),
                           getattr(cfr, k)) for k in ("depth", "face_id", "bary"))
                cstr = f" {comp:7.1f} ({comp_cpu:6.1f})" + " {ratio_c}" + f" {compile_s:9.1f}" + \
                    ("" if same else "  COMPILED FRAGMENTS DIFFER")
            if peer is not None:
                (theirs, theirs_cpu), (bz, face) = peer.bench(v, f, K, w2c, size, args.frames, not args.no_reuse)
                ratio = f"{ours / theirs:7.2f}"
                tstr = f"{theirs:7.1f} ({theirs_cpu:6.1f})"
                extra = ""
                if args.check:
                    d_ours = frags.depth.cpu().numpy()
                    both = (d_ours > 0) & (bz[..., 3] > 0)
                    agree = np.mean(np.abs(d_ours[both] - bz[..., 3][both]) < 1e-3)
                    cov = np.mean((d_ours > 0) == (bz[..., 3] > 0))
                    extra = f"  (depth agree {agree:.4f}, coverage agree {cov:.4f})"
            else:
                ratio, tstr, extra = "      -", f"{'-':>16}", ""
            if cstr:
                cstr = cstr.replace("{ratio_c}", f"{comp / theirs:7.2f}" if peer is not None else "      -")
            print(f"{name:<10} {size[1]:>4}x{size[0]:<5} {len(f):>7} {ostr:>16} {tstr:>16} {ratio}{cstr}{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
