"""Shared command line of the experiment scripts (public API only)."""

import argparse
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent


def parse(name, description):
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--config", type=Path, default=HERE / "configs" / f"{name}.toml",
                    help="TOML config of the sweep")
    ap.add_argument("--out", type=Path, default=Path("experiments_out") / name,
                    help="directory for the per-case results and the summary")
    ap.add_argument("--backend", choices=["loky", "dask", "serial"], default="loky")
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--scheduler", default=None,
                    help="dask scheduler address (default: a LocalCluster on 127.0.0.1)")
    args = ap.parse_args()
    config = tomllib.loads(args.config.read_text())
    return args, config


def write_summary(out, records, columns):
    """A CSV of the finished cases (written after the sweep; the per-case files are the data)."""
    import csv

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in records:
            flat = {**r["case"], **r["result"]}
            w.writerow([flat.get(c, "") for c in columns])
    print(f"wrote {out / 'summary.csv'} ({len(records)} cases)")


def save_figure(fig, out, name):
    """Write the sweep's figure beside its summary (and leave it open: the docs' gallery, which
    runs these scripts, shows the figures they leave open)."""
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=120)
    print(f"wrote {out / (name + '.png')}")


_GALLERY_OUT = []


def gallery_argv(gallery_conf, script_vars):
    """The docs' gallery (``reset_argv`` of docs/conf.py) runs each experiment with a fresh
    ``--out``, one temporary directory per build: a build never resumes the cases of another."""
    import tempfile

    if not _GALLERY_OUT:
        _GALLERY_OUT.append(Path(tempfile.mkdtemp(prefix="qdesign-gallery-")))
    return ["--out", str(_GALLERY_OUT[0] / Path(script_vars["src_file"]).stem)]
