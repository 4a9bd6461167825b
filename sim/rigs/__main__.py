"""`python -m sim.rigs import|export ...`: rigs from calibration files and back (sim/rigs/calibration.py).

    python -m sim.rigs import calibration.json --format licampose --floor-z -1.235 --lidar mid100 \
        --out conf/rig/my_court.yaml
    python -m sim.rigs import images/ --format licampose_sync --lidar mid100 --out conf/rig/sync.yaml
    python -m sim.rigs import cams.yaml --format opencv --out conf/rig/lab.yaml
    python -m sim.rigs export panoptic --format opencv --out panoptic_cameras.yaml
    python -m sim.rigs export random --format opencv seed=3      # Hydra overrides after the rig
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sim.errors import cli_entry


def _export(args) -> None:
    from hydra import compose, initialize_config_dir

    from sim.app import CONF_DIR
    from sim.config import ConfigError, load_config
    from sim.rigs import build_cameras, build_lidars
    from sim.rigs.calibration import export_opencv

    rig = args.rig
    rig_path = Path(rig)
    overrides = list(args.overrides)
    if rig_path.suffix in (".yaml", ".yml") and rig_path.is_file():
        # a rig file outside conf/rig: load it as the `rig` section of the default composition
        import yaml

        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        from omegaconf import OmegaConf

        data = OmegaConf.to_container(cfg, resolve=True)
        try:
            data["rig"] = {k: v for k, v in (yaml.safe_load(rig_path.read_text()) or {}).items()
                           if k != "defaults"}
        except yaml.YAMLError as e:
            raise ConfigError(f"{rig_path}: not YAML ({' '.join(str(e).split())[:100]})") from None
    else:
        if not (Path(CONF_DIR) / "rig" / f"{rig}.yaml").is_file():
            options = sorted(p.stem for p in (Path(CONF_DIR) / "rig").glob("*.yaml"))
            raise ConfigError(f"rig: unknown rig {rig!r} (conf/rig: {', '.join(options)}; or a .yaml file)")
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            data = compose("config", overrides=[f"rig={rig}", *overrides])
    sim_cfg = load_config(data)
    cams = build_cameras(sim_cfg.rig)
    lidars = {l.name: l.pose for l in build_lidars(sim_cfg.rig, sim_cfg.lidar)}
    text = export_opencv(cams, lidars)
    if args.out:
        from sim.atomic import write_text_atomic

        write_text_atomic(Path(args.out), text)
        print(f"wrote {args.out} ({len(cams)} cameras)")
    else:
        sys.stdout.write(text)


def _import(args) -> None:
    from sim.rigs.calibration import import_rig, lens_warnings, write_rig_yaml

    rig, header = import_rig(args.file, args.format, name=args.name, floor_z=args.floor_z,
                             bounds=args.bounds, lidar=args.lidar, lidar_offset=args.lidar_offset,
                             num_people=args.num_people, image_size=args.image_size)
    out = write_rig_yaml(rig, header, args.out)
    for line in lens_warnings(rig):
        print(f"import: warning: {line}", file=sys.stderr)
    print(f"wrote {out} ({len(rig['nodes'])} nodes, bounds {rig['bounds']}); "
          f"simulate it with: python -m sim rig={out.stem}" if out.parent.name == "rig" else f"wrote {out}")


@cli_entry
def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m sim.rigs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    imp = sub.add_parser("import", help="a rig config from a calibration file")
    imp.add_argument("file", help="calibration file (licampose_sync: the folder of camera_<n>.txt)")
    imp.add_argument("--format", required=True, choices=["licampose", "licampose_sync", "opencv"])
    imp.add_argument("--out", required=True, help="rig file to write, e.g. conf/rig/NAME.yaml")
    imp.add_argument("--name", default=None, help="rig name (default: the --out file's stem)")
    imp.add_argument("--lidar", default=None, help="LiDAR model of every node (default: the lidar group)")
    imp.add_argument("--floor-z", type=float, default=0.0,
                     help="the floor's z in the file's frame (BasketBall: -1.235); it becomes z = 0")
    imp.add_argument("--bounds", type=float, nargs=4, default=None, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                     help="area people move in, file frame (default: what >= 2 cameras see)")
    imp.add_argument("--lidar-offset", type=float, nargs=3, default=[0.0, 0.0, 0.15], metavar=("DX", "DY", "DZ"),
                     help="LiDAR position from its camera centre when the file has no LiDAR pose")
    imp.add_argument("--image-size", type=int, nargs=2, default=[2048, 1536], metavar=("W", "H"),
                     help="image size where the file has none (default 2048 1536)")
    imp.add_argument("--num-people", type=int, default=4)
    exp = sub.add_parser("export", help="a rig's cameras (and LiDAR poses) as a calibration file")
    exp.add_argument("rig", help="a rig of conf/rig (e.g. panoptic) or a rig .yaml file")
    exp.add_argument("--format", required=True, choices=["opencv"])
    exp.add_argument("--out", default=None, help="file to write (default: stdout)")
    exp.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. seed=3 for rig=random")
    args = ap.parse_args(argv)
    if args.command == "import":
        if args.name is None:
            args.name = Path(args.out).stem
        _import(args)
    else:
        _export(args)


if __name__ == "__main__":
    main()
