"""Make the documentation's figures and example outputs with the tool itself.

    python scripts/docs_figures.py [OUT]    # default docs/images

Runs the commands the guides show (``latency-model run``, ``budget``, ``faults``, ``loop``, ``frame-rate``) into a temporary
directory, copies the figures they write into OUT (the guides' images, committed) and saves each command's
printed output next to them as ``<job>.txt`` (pasted into the guides). Every figure is drawn by the package's
own plot code. About 3 minutes on a 2-core machine; name jobs (run, budget,
faults, loop, frame-rate, rotor, fmu) to make only those.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: job: (command after ``latency-model``, the figures to keep, renamed ``<job>_<name>``)
JOBS = {
    "run": (["run", "scenarios/paper_2011.toml", "--out", "{out}"],
            ["timeline.png", "bode.png", "history.png", "correlation.png", "transient.png", "plant.png"]),
    "budget": (["budget", "scenarios/paper_2011.toml", "--plot", "{out}"],
               ["feasibility.png", "slack_vs_blades.png", "latency_vs_baud.png"]),
    "faults": (["faults", "scenarios/faults_dead_outboard.toml", "--out", "{out}"], ["faults.png"]),
    "loop": (["loop", "scenarios/paper_2011_rsf.toml", "--out", "{out}"],
             ["loop_root_locus.png", "loop_damping.png"]),
    "frame-rate": (["frame-rate", "scenarios/paper_2011_rsf.toml", "--out", "{out}"], ["frame_rate.png"]),
}


def fmu_png(dest: Path) -> None:
    """The simulation-export guide's figure: notebook 08's sampled FMU against the discrete-event estimate
    (the notebook executed, or its copy executed from the same sources)."""
    import base64
    import importlib.util

    spec = importlib.util.spec_from_file_location("executed_notebooks", ROOT / "docs" / "_hooks" / "notebooks.py")
    nbs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(nbs)
    nb = nbs.executed(ROOT / "notebooks" / "08_simulation_export.ipynb")
    png = next(o["data"]["image/png"] for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {}))
    (dest / "fmu_sampled_vs_des.png").write_bytes(base64.b64decode(png))
    print("fmu: fmu_sampled_vs_des.png")


def port_timeline_png(dest: Path) -> None:
    """The what-if guide's figure: one frame of four blades on two hub ports relaying onto one slipring."""
    import latency_model as lm
    from latency_model.plots._figure import write_png
    from latency_model.plots.rotor import port_timeline

    two = lm.run(ROOT / "scenarios/four_blades_two_ports.toml", duration_s=0.2,
                 overrides={"flap.enabled": False}, keep_frames=[2])
    write_png(port_timeline(two, frame=2), dest / "port_timeline.png")
    print("rotor: port_timeline.png")


def main(argv: list[str]) -> int:
    dest = Path(argv[0]) if argv else ROOT / "docs" / "images"
    dest.mkdir(parents=True, exist_ok=True)
    jobs = argv[1:] or [*JOBS, "rotor", "fmu"]
    if "rotor" in jobs:
        port_timeline_png(dest)
    if "fmu" in jobs:
        fmu_png(dest)
    jobs = [j for j in jobs if j not in ("rotor", "fmu")]
    with tempfile.TemporaryDirectory() as tmp:
        for job in jobs:
            cmd, figures = JOBS[job]
            out = Path(tmp) / job
            args = [a.replace("{out}", str(out)) for a in cmd]
            p = subprocess.run([sys.executable, "-m", "latency_model", "-q", *args], cwd=ROOT, capture_output=True,
                               text=True)
            if p.returncode not in (0,):
                print(p.stderr, file=sys.stderr)
                return p.returncode
            (dest / f"{job}.txt").write_text(f"$ latency-model {' '.join(cmd).replace('{out}', 'OUT')}\n{p.stdout}")
            for name in figures:
                shutil.copyfile(out / name, dest / (name if job in ("run", "budget", "loop", "frame-rate") else f"{job}_{name}"))
            print(f"{job}: {', '.join(figures)}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
