"""Preview one frame of a dataset as a PNG: every camera image with the projected skeletons (solid,
from the 3D labels), the simulated 2D detections (dots) and the LiDAR points coloured by person; and
a bird's-eye view of the merged point cloud with the 3D boxes and track ids.

    python -m sim.preview data/sim/basketball_s0 --frame 0 --out preview.png
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from sim.dataset import SimDataset
from sim.skeleton import BONES15

PALETTE = np.array([[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48],
                    [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212],
                    [0, 128, 128], [220, 190, 255], [170, 110, 40], [255, 250, 200], [128, 0, 0]])


def person_color(pid: int) -> tuple:
    return tuple(int(c) for c in PALETTE[int(pid) % len(PALETTE)])


def draw_view(ds: SimDataset, frame, v: int, max_width: int = 640) -> Image.Image:
    cam = frame.cameras[v]
    scale = ds.rig.image_scale
    if ds.meta.get("images"):
        img = Image.fromarray(ds.images(frame.index)[v]).convert("RGB")
    else:
        img = Image.new("RGB", (int(round(cam.width * scale)), int(round(cam.height * scale))), (20, 20, 20))
    s = img.width / cam.width  # labels are in calibrated (full-resolution) pixels
    draw = ImageDraw.Draw(img)
    uv, depth = cam.project(frame.points)
    ok = cam.in_image(uv) & (depth > 0)
    for (u, w), pid in zip(uv[ok], frame.point_person[ok]):
        c = (150, 150, 150) if pid < 0 else person_color(pid)
        x, y = (u + 0.5) * s - 0.5, (w + 0.5) * s - 0.5
        draw.point((x, y), fill=c)
    for p, pid in enumerate(frame.person_ids):
        col = person_color(pid)
        j2 = (frame.joints2d[p, v] + 0.5) * s - 0.5
        for a, b in BONES15:
            if frame.in_image[p, v, a] and frame.in_image[p, v, b]:
                width = 2 if frame.visible[p, v, a] and frame.visible[p, v, b] else 1
                draw.line([tuple(j2[a]), tuple(j2[b])], fill=col, width=width)
        det = frame.det2d[p, v]
        for u, w, sc in det:
            if sc > 0 and np.isfinite(u):
                x, y = (u + 0.5) * s - 0.5, (w + 0.5) * s - 0.5
                draw.ellipse([x - 2, y - 2, x + 2, y + 2], outline=(255, 255, 255))
    draw.text((5, 5), f"{cam.name}  frame {frame.index}", fill=(255, 255, 255))
    if img.width > max_width:
        img = img.resize((max_width, int(img.height * max_width / img.width)))
    return img


def draw_bev(frame, bounds, size: int = 640) -> Image.Image:
    pts = frame.points
    xmin, xmax, ymin, ymax = bounds
    margin = 0.1 * max(xmax - xmin, ymax - ymin)
    xmin, xmax, ymin, ymax = xmin - margin, xmax + margin, ymin - margin, ymax + margin
    k = size / max(xmax - xmin, ymax - ymin)
    W, H = int((xmax - xmin) * k), int((ymax - ymin) * k)
    img = Image.new("RGB", (W, H), (0, 0, 0))
    draw = ImageDraw.Draw(img)

    def to_px(x, y):
        return (x - xmin) * k, (ymax - y) * k

    above_ground = pts[:, 2] > 0.05
    for (x, y, _), pid, ag in zip(pts, frame.point_person, above_ground):
        if pid >= 0:
            draw.point(to_px(x, y), fill=person_color(pid))
        elif ag:
            draw.point(to_px(x, y), fill=(120, 120, 120))
    for box, pid in zip(frame.boxes, frame.person_ids):
        cx, cy, _, l, w, _, yaw = box
        c, s = np.cos(yaw), np.sin(yaw)
        corners = [(cx + c * dx - s * dy, cy + s * dx + c * dy)
                   for dx, dy in ((l / 2, w / 2), (l / 2, -w / 2), (-l / 2, -w / 2), (-l / 2, w / 2))]
        draw.polygon([to_px(*p) for p in corners], outline=person_color(pid))
        draw.line([to_px(cx, cy), to_px(cx + c * 0.5, cy + s * 0.5)], fill=person_color(pid))
        draw.text(to_px(cx + 0.3, cy + 0.3), str(int(pid)), fill=(255, 255, 255))
    draw.text((5, 5), f"bird's-eye view, {len(pts)} points", fill=(255, 255, 255))
    return img


def preview(path, frame: int = 0, out=None) -> Path:
    ds = SimDataset(path)
    f = ds.frame(frame)
    views = [draw_view(ds, f, v) for v in range(len(f.cameras))]
    bounds = ds.meta["config"]["rig"]["bounds"]
    tiles = views + [draw_bev(f, bounds)]
    th = 360  # every tile at the same height, laid out in rows of up to 3
    tiles = [t.resize((max(1, int(t.width * th / t.height)), th)) for t in tiles]
    cols = 2 if len(tiles) <= 4 else 3
    rows = [tiles[r:r + cols] for r in range(0, len(tiles), cols)]
    width = max(sum(t.width for t in row) for row in rows)
    sheet = Image.new("RGB", (width, th * len(rows)), (40, 40, 40))
    for r, row in enumerate(rows):
        x = 0
        for t in row:
            sheet.paste(t, (x, r * th))
            x += t.width
    out = Path(out or Path(path) / f"preview_{frame:05d}.png")
    sheet.save(out)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    print(preview(args.dataset, args.frame, args.out))


if __name__ == "__main__":
    main()
