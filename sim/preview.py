"""Preview one frame of a dataset as a PNG: every camera image with the projected skeletons (solid,
from the 3D labels), the simulated 2D detections (dots) and the LiDAR points coloured by person; a
bird's-eye view of the merged point cloud with the 3D boxes and track ids; and the rig's layout.

    python -m sim.preview data/sim/basketball_s0 --frame 0 --out preview.png
    python -m sim.preview --layout rig=random seed=3 --out layout.png   # a rig, before simulating

The layout (bird's-eye view) shows the capture area, each camera with its horizontal field of view,
image size and whether it has lens distortion, and each LiDAR with its model.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from sim.dataset import SimDataset, rig_settings
from sim.errors import cli_entry
from sim.geometry import from_box_frame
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
        # the footprint's corners, then the heading's tip 0.5 m ahead of the centre
        *corners, tip = from_box_frame(np.array([(l / 2, w / 2), (l / 2, -w / 2), (-l / 2, -w / 2),
                                                 (-l / 2, w / 2), (0.5, 0.0)]), yaw, (cx, cy))
        draw.polygon([to_px(*p) for p in corners], outline=person_color(pid))
        draw.line([to_px(cx, cy), to_px(*tip)], fill=person_color(pid))
        draw.text(to_px(cx + 0.3, cy + 0.3), str(int(pid)), fill=(255, 255, 255))
    draw.text((5, 5), f"bird's-eye view, {len(pts)} points", fill=(255, 255, 255))
    return img


LIDAR_COLORS = {"mid40": (255, 140, 0), "mid100": (0, 200, 255), "multiline": (120, 255, 120),
                "random": (255, 80, 200)}


def _label(draw, img, xy, text: str, color) -> None:
    """`text` at xy, or ending there when it would run past the picture's right edge (a node on
    the right of the rig), kept inside the picture vertically."""
    x, y = xy
    width = draw.textlength(text)
    if x + width > img.width - 2:
        x = max(0.0, x - width)
    draw.text((x, min(max(0.0, y), img.height - 12.0)), text, fill=color)


def draw_layout(cameras, lidars, bounds, size: int = 640, title: str = "") -> Image.Image:
    """Bird's-eye view of a rig: `cameras` (sim.geometry.Camera), `lidars` [(name, 4x4 pose,
    model name)], the capture area `bounds` [xmin, xmax, ymin, ymax]."""
    xs = [bounds[0], bounds[1]] + [c.center[0] for c in cameras] + [p[0, 3] for _, p, _ in lidars]
    ys = [bounds[2], bounds[3]] + [c.center[1] for c in cameras] + [p[1, 3] for _, p, _ in lidars]
    margin = 0.12 * max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    xmin, xmax, ymin, ymax = min(xs) - margin, max(xs) + margin, min(ys) - margin, max(ys) + margin
    k = size / max(xmax - xmin, ymax - ymin)
    img = Image.new("RGB", (int((xmax - xmin) * k), int((ymax - ymin) * k)), (0, 0, 0))
    draw = ImageDraw.Draw(img)

    def px(x, y):
        return (x - xmin) * k, (ymax - y) * k

    draw.rectangle([px(bounds[0], bounds[3]), px(bounds[1], bounds[2])], outline=(110, 110, 110))
    reach = 0.35 * max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    for cam in cameras:
        c = cam.center
        # the horizontal FOV: rays through the left and right ends of the principal row
        rays = cam.pixel_rays(np.array([[0.0, cam.K[1, 2]], [cam.width - 1.0, cam.K[1, 2]],
                                        [cam.K[0, 2], cam.K[1, 2]]]))
        color = (255, 255, 255)
        for d in rays[:2]:
            h = np.hypot(d[0], d[1]) or 1.0
            draw.line([px(c[0], c[1]), px(c[0] + reach * d[0] / h, c[1] + reach * d[1] / h)], fill=color)
        draw.ellipse([px(c[0], c[1])[0] - 4, px(c[0], c[1])[1] - 4, px(c[0], c[1])[0] + 4,
                      px(c[0], c[1])[1] + 4], fill=color)
        lens = " dist" if np.any(cam.dist) else ""
        _label(draw, img, px(c[0], c[1]), f" {cam.name} {cam.width}x{cam.height}{lens} z={c[2]:.1f}", color)
    for name, pose, model in lidars:
        x, y = pose[0, 3], pose[1, 3]
        color = LIDAR_COLORS.get(model, (200, 200, 200))
        u, v = px(x, y)
        draw.rectangle([u - 3, v - 3, u + 3, v + 3], outline=color)
        fwd = pose[:2, 0] / (np.hypot(*pose[:2, 0]) or 1.0)
        draw.line([(u, v), px(x + 0.5 * reach * fwd[0], y + 0.5 * reach * fwd[1])], fill=color)
        _label(draw, img, (u + 4, v + 6), f"{model}", color)
    draw.text((5, 5), title or f"rig layout: {len(cameras)} cameras, {len(lidars)} LiDARs",
              fill=(255, 255, 255))
    return img


def layout_from_overrides(overrides, out) -> Path:
    """The layout of the rig a config (Hydra overrides, e.g. rig=random seed=3) describes."""
    from sim.app import compose_config
    from sim.rigs import build_cameras, build_lidars

    cfg = compose_config(overrides)
    lidars = [(l.name, l.pose, l.model_config.model) for l in build_lidars(cfg.rig, cfg.lidar)]
    img = draw_layout(build_cameras(cfg.rig), lidars, cfg.rig.bounds,
                      title=f"rig {cfg.rig.name}, seed {cfg.seed}: {len(cfg.rig.nodes)} nodes")
    out = Path(out or f"layout_{cfg.rig.name}_s{cfg.seed}.png")
    save_image(img, out)
    return out


def preview(path, frame: int = 0, out=None) -> Path:
    ds = SimDataset(path)
    f = ds.frame(frame)
    views = [draw_view(ds, f, v) for v in range(len(f.cameras))]
    bounds = rig_settings(ds.meta).get("bounds")
    if bounds is None:  # a dataset that records no capture area: the frame's points' extent
        xy = f.points[:, :2] if len(f.points) else np.zeros((1, 2))
        bounds = [float(xy[:, 0].min()), float(xy[:, 0].max()) + 1e-3, float(xy[:, 1].min()), float(xy[:, 1].max()) + 1e-3]
    lidars = [(l.name, l.pose, l.model.get("model", "?")) for l in ds.rig.lidars]
    tiles = views + [draw_bev(f, bounds), draw_layout(f.cameras, lidars, bounds)]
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
    save_image(sheet, out)
    return out


def save_image(img: Image.Image, out: Path) -> None:
    """Save atomically in the format of out's extension (PNG when it names none PIL knows), so an
    interrupted preview never leaves half a picture under the real name."""
    from sim.atomic import atomic_path

    fmt = Image.registered_extensions().get(out.suffix.lower(), "PNG")
    with atomic_path(out) as tmp:
        img.save(tmp, format=fmt)


@cli_entry
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", nargs="?", help="dataset folder (or, with --layout, Hydra overrides)")
    ap.add_argument("--frame", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--layout", action="store_true",
                    help="draw the rig a config describes instead (the remaining arguments are Hydra "
                         "overrides, e.g. rig=random seed=3)")
    args, rest = ap.parse_known_args(argv)
    if args.layout:
        overrides = ([args.dataset] if args.dataset else []) + rest
        print(layout_from_overrides(overrides, args.out))
        return
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.dataset is None:
        ap.error("give a dataset folder, or --layout with Hydra overrides")
    print(preview(args.dataset, args.frame, args.out))


if __name__ == "__main__":
    main()
