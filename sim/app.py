"""Hydra entry point: `python -m sim [overrides]`, e.g.

    python -m sim rig=basketball frames=20 out=data/sim/court
    python -m sim -m rig=basketball,panoptic                     # a sweep, one dataset per rig
    python -m sim -m rig=basketball,panoptic hydra/launcher=joblib  # jobs in parallel on local cores
    python -m sim -m seed=0,1,2 hydra/launcher=slurm               # on a Slurm cluster (submitit)
"""
from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


def compose_config(overrides=()):
    """The validated SimConfig of conf/config.yaml with Hydra overrides (outside a Hydra run)."""
    from hydra import compose, initialize_config_dir

    from sim.config import load_config

    with initialize_config_dir(CONF_DIR, version_base="1.3"):
        return load_config(compose("config", overrides=list(overrides)))


def run(cfg) -> Path:
    """Validate, then generate. Known problems (a config key, the output folder, a missing input
    file) exit with one line on stderr (status 2) and nothing written; anything else is a bug and
    keeps its traceback."""
    from sim.config import ConfigError, load_config
    from sim.errors import UserError, one_line
    from sim.generate import generate_dataset

    try:
        sim_cfg = load_config(cfg)
        out = generate_dataset(sim_cfg)
    except ConfigError as e:
        print(f"config error: {one_line(e)}", file=sys.stderr)
        sys.exit(2)
    except UserError as e:
        print(f"error: {one_line(e)}", file=sys.stderr)
        sys.exit(2)
    print(f"dataset: {out} ({sim_cfg.frames} frames, rig {sim_cfg.rig.name}, seed {sim_cfg.seed})")
    return out


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def main(cfg: DictConfig) -> None:
    from sim.errors import one_line_warnings

    with one_line_warnings():
        run(cfg)


def _precheck_overrides(argv: list[str]) -> None:
    """Compose once before Hydra does, so an override Hydra rejects (unknown key, unknown group
    option, bad syntax) is reported as one line instead of Hydra's multi-line report."""
    from sim.config import ConfigError, check_group_overrides

    try:
        check_group_overrides(argv)
    except ConfigError as e:
        print(f"config error: {e}", file=sys.stderr)
        sys.exit(2)
    if any(a.startswith("-") for a in argv):  # -m sweeps, --help, --cfg ...: leave to Hydra
        return
    overrides = [a for a in argv if not a.lstrip("+~").startswith(("hydra.", "hydra/"))]
    from hydra import compose, initialize_config_dir

    try:
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            compose("config", overrides=overrides)
    except Exception as e:  # Hydra's composition and override-parser errors
        text = " ".join(str(e).split())
        print(f"config error: {text}", file=sys.stderr)
        sys.exit(2)


def _keeps_sweep_dir(argv: list[str]) -> bool:
    """A sweep keeps Hydra's sweep directory when the user names one, or when its launcher writes
    job logs there (submitit / Slurm: the only record of a failed cluster job)."""
    return any(a.startswith(("hydra.sweep.dir=", "hydra/launcher=submitit", "hydra/launcher=slurm"))
               for a in argv)


def _job_values(overrides) -> dict[str, str]:
    """{key: value} of a job's override strings ("+" / "~" prefixes dropped)."""
    return {k.lstrip("+~"): v for k, v in (o.split("=", 1) for o in overrides if "=" in o)}


def _suffix(values: dict[str, str], keys) -> str:
    """"frames-2_lidar.fov_deg-30": the named keys' values as a folder-name suffix. Characters a
    folder name should not hold are %-escaped (`a/b` -> `a%2Fb`), so two values never give one name
    (`-1` stays `-1`: `lidar.seed_offset--1`, `lidar.seed_offset-1`)."""
    from urllib.parse import quote

    return "_".join(f"{quote(k, safe='._-+')}-{quote(str(values[k]), safe='._-+')}" for k in keys if k in values)


def sweep_name(*keys) -> str:
    """OmegaConf resolver `${sim_sweep_name:frames,lidar.fov_deg}`: this Hydra job's values of the
    named overrides as a folder-name suffix (see _suffix)."""
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import OmegaConf

    # unresolved: the list holds this very out= override, whose value calls this resolver
    task = OmegaConf.to_container(HydraConfig.get().overrides.task, resolve=False)
    return _suffix(_job_values(task), [str(k) for k in keys])


def _register_resolvers() -> None:
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("sim_sweep_name"):
        OmegaConf.register_new_resolver("sim_sweep_name", sweep_name)


_register_resolvers()   # at import: sweep jobs run in other processes (joblib, Slurm) import this module


def _sweep_jobs(argv: list[str]) -> tuple[list, list[list[str]]]:
    """A `-m` command line's parsed overrides and its jobs (each a list of overrides), as Hydra's
    basic sweeper splits them; ([], []) for a line Hydra reports itself (syntax, sweep type)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    overrides = [a for a in argv if not a.startswith("-") and not a.lstrip("+~").startswith(("hydra.", "hydra/"))]
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
        return parsed, BasicSweeper.split_arguments(parsed, None)[0]
    except Exception:
        return [], []


_COMPOSED: dict = {}


def _compose_jobs(jobs: list[list[str]]) -> list:
    """Each job's composed config (or the exception composing it raised), once a command line:
    the sweep checks (check_sweep_jobs, separate_sweep_outputs) both need them."""
    key = tuple(map(tuple, jobs))
    if key not in _COMPOSED:
        from hydra import compose, initialize_config_dir

        out = []
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            for job in jobs:
                try:
                    out.append(compose("config", overrides=job))
                except Exception as e:   # Hydra's own errors: each job reports its own
                    out.append(e)
        _COMPOSED.clear()
        _COMPOSED[key] = out
    return _COMPOSED[key]


def check_sweep_jobs(argv: list[str]) -> None:
    """Validate every job of a `-m` sweep before the first runs: a bad value in one job
    (`frames=2,abc`) stopped the sweep only when that job came, after the jobs before it had
    written their datasets. One line naming the job (or "every job", when the key is not swept)
    and the key, exit 2. Sweeps of more than 256 jobs are checked by each job as it starts; so is a
    config that needs Hydra's run-time values."""
    from sim.config import ConfigError, load_config
    from sim.errors import one_line

    parsed, jobs = _sweep_jobs(argv)
    if not 2 <= len(jobs) <= 256:
        return
    swept = [o.get_key_element().lstrip("+~") for o in parsed
             if o.is_sweep_override() and len(list(o.sweep_string_iterator())) > 1]
    for job, cfg in zip(jobs, _compose_jobs(jobs)):
        if isinstance(cfg, Exception):
            continue
        try:
            load_config(cfg)
        except ConfigError as e:
            text = one_line(e)
            key = text.split(":", 1)[0]
            values = _job_values(job)
            bad = [k for k in swept if key == k or key.startswith(k + ".")]
            name = f"sweep job {' '.join(f'{k}={values.get(k)}' for k in bad)}" if bad else "every sweep job"
            print(f"config error: {name}: {text} (no job was run)", file=sys.stderr)
            sys.exit(2)
        except Exception:  # Hydra's run-time values (${hydra:...}): left to the job
            continue


def separate_sweep_outputs(argv: list[str]) -> list[str]:
    """Overrides that give each job of a `-m` sweep its own dataset folder. Why: `out` names the
    rig and seed only, so `-m frames=2,3` sent both jobs to one folder (the second refused it, or,
    run in parallel, both wrote into it). Where jobs' `out` coincide: without an `out=` override
    each job gets `<out>_<swept key>-<value>...` (printed); with one, the sweep stops with one line
    before any job runs. Sweeps of more than 256 jobs are not checked."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    parsed, jobs = _sweep_jobs(argv)
    if not 2 <= len(jobs) <= 256:
        return []
    swept = [o.get_key_element().lstrip("+~") for o in parsed
             if o.is_sweep_override() and len(list(o.sweep_string_iterator())) > 1]
    outs: dict[str, list] = {}
    try:
        with initialize_config_dir(CONF_DIR, version_base="1.3"):
            raw_out = OmegaConf.to_container(compose("config", overrides=[]), resolve=False)["out"]
        for job, cfg in zip(jobs, _compose_jobs(jobs)):
            if isinstance(cfg, Exception):
                raise cfg
            outs.setdefault(str(cfg.out), []).append(_job_values(job))
    except Exception:  # an out= that needs Hydra's run-time values, a bad value: left to Hydra
        return []
    shared = {out: jobs for out, jobs in outs.items() if len(jobs) > 1}
    if not shared:
        return []
    out, clash = next(iter(shared.items()))
    differ = [k for k in swept if len({values.get(k) for values in clash}) > 1]
    user_out = next((o for o in parsed if o.get_key_element().lstrip("+~") == "out"), None)
    if user_out is not None:
        job = lambda values: " ".join(f"{k}={values.get(k)}" for k in differ)  # noqa: E731
        written = user_out.input_line.split("=", 1)[1].strip("'\"")    # as typed, interpolations kept
        hint = f"{written}_" + "_".join(f"${{{k}}}" for k in differ)
        print(f"config error: out: the sweep's jobs {job(clash[0])} and {job(clash[1])} would both write "
              f"{out}; put the swept keys in out (e.g. out='{hint}') or drop out=", file=sys.stderr)
        sys.exit(2)
    # the shortest suffix that gives every job of other settings its own folder: without rig and
    # seed (in the default out already), else with every swept key
    short = [k for k in swept if not (k in ("rig", "seed") and "${" + ("rig.name" if k == "rig" else k) in raw_out)]
    for keys in (short, swept):
        folders: dict[str, set] = {}
        for o, jobs in outs.items():
            for values in jobs:
                folders.setdefault(f"{o}_{_suffix(values, keys)}", set()).add(tuple(values.get(k) for k in swept))
        if all(len(settings) == 1 for settings in folders.values()):   # the same settings may share one
            break
    else:
        print(f"config error: out: the sweep's jobs would share folders (e.g. {out}); set out= naming the "
              f"swept keys ({', '.join(differ)})", file=sys.stderr)
        sys.exit(2)
    names = list(folders)
    print(f"sweep: the jobs would share {out}; each writes its own folder instead "
          f"({', '.join(names[:3])}{', ...' if len(names) > 3 else ''})", file=sys.stderr)
    return [f"out='{raw_out}_${{sim_sweep_name:{','.join(keys)}}}'"]


def cli() -> None:
    argv = sys.argv[1:]
    _precheck_overrides(argv)
    if not any(a in ("-m", "--multirun") for a in argv):
        main()
        return
    check_sweep_jobs(argv)
    sys.argv += separate_sweep_outputs(argv)
    if _keeps_sweep_dir(argv):
        main()
        return
    # a sweep's multirun.yaml and per-job folders go to a temporary folder, removed afterwards
    import shutil
    import tempfile

    sweep_dir = tempfile.mkdtemp(prefix="sim-sweep-")
    sys.argv.append(f"hydra.sweep.dir={sweep_dir}")
    try:
        main()
    finally:
        shutil.rmtree(sweep_dir, ignore_errors=True)
