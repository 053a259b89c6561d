"""Drive an exported FMU with two independent importers: fmpy (``FMU2Slave``) and the C harness (``harness.c``,
dlopen and the fmi2 C API, compiled here with the system C compiler); and make the inputs from a model's truth.

Both step the FMU over given communication points ``t`` with given input values at them. ``mode=0`` reads the
outputs after each step, before the next inputs are set (the order of fmpy's ``simulate_fmu``); ``mode=1`` sets
the inputs at ``t`` and reads the outputs at ``t`` before stepping on.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
INCLUDE = HERE.parents[1] / "latency_model" / "fmu" / "include"


def compiler() -> str | None:
    """The C compiler, or None."""
    return shutil.which("gcc") or shutil.which("cc")


def compile_harness(out_dir, *, fmi_version: int = 2) -> Path:
    """Build the C importer (FMI 2.0, or 3.0) into ``out_dir`` and return its path."""
    exe = Path(out_dir) / f"fmu_harness{fmi_version}"
    flags = ["-DFMI3"] if fmi_version == 3 else []
    subprocess.run([compiler(), "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", *flags, "-I", str(INCLUDE),
                    str(HERE / "harness.c"), "-o", str(exe), "-ldl"], check=True, capture_output=True, text=True)
    return exe


def read_description(fmu_path) -> tuple[str, str, dict]:
    """``(modelIdentifier, guid or instantiation token, {name: (type, value reference)})`` read from the archive
    with the standard library's XML parser (not fmpy's); FMI 2.0 or 3.0."""
    with zipfile.ZipFile(fmu_path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    mid = root.find("CoSimulation").get("modelIdentifier")
    variables = {}
    for sv in root.find("ModelVariables"):
        typ = sv.tag if root.get("fmiVersion", "").startswith("3") else next(iter(sv)).tag
        variables[sv.get("name")] = (typ, int(sv.get("valueReference")))
    return mid, root.get("guid") or root.get("instantiationToken"), variables


def extract_library(fmu_path, out_dir) -> Path:
    """The archive's ``binaries/<platform>/<id>.so``, extracted into ``out_dir``."""
    mid, _, _ = read_description(fmu_path)
    with zipfile.ZipFile(fmu_path) as z:
        name = next(n for n in z.namelist() if n.startswith("binaries/") and n.endswith(f"/{mid}.so"))
        z.extract(name, out_dir)
    return Path(out_dir) / name


def run_harness(exe, fmu_path, work_dir, *, t, inputs: dict, outputs, int_outputs=("status",), params=None,
                int_params=None, mode: int = 0, repeat: int = 1) -> tuple[dict, float]:
    """Step the FMU with the C harness; returns ``({output: values at t}, wall time of the stepping [s])``."""
    _, guid, var = read_description(fmu_path)
    lib = extract_library(fmu_path, work_dir)
    params, int_params = params or {}, int_params or {}
    names_in = list(inputs)
    hdr = struct.pack("6i", len(t), len(names_in), len(outputs), len(int_outputs), len(params), len(int_params))
    vrs = [var[n][1] for n in names_in] + [var[n][1] for n in outputs] + [var[n][1] for n in int_outputs]
    vrs += [var[n][1] for n in params] + [var[n][1] for n in int_params]
    body = struct.pack(f"{len(vrs)}I", *vrs)
    body += np.asarray(list(params.values()), dtype=np.float64).tobytes()
    body += np.asarray(list(int_params.values()), dtype=np.int32).tobytes()
    rows = np.column_stack([np.asarray(t, float)] + [np.asarray(inputs[n], float) for n in names_in])
    src = Path(work_dir) / "inputs.bin"
    dst = Path(work_dir) / "outputs.bin"
    src.write_bytes(hdr + body + np.ascontiguousarray(rows).tobytes())
    proc = subprocess.run([str(exe), str(lib), guid, str(src), str(dst), str(mode), str(repeat)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"harness failed ({proc.returncode}): {proc.stderr}")
    res = np.fromfile(dst, dtype=np.float64).reshape(len(t), len(outputs) + len(int_outputs))
    out = {n: res[:, i] for i, n in enumerate(list(outputs) + list(int_outputs))}
    return out, float(proc.stdout.strip())


def run_fmpy(fmu_path, *, t, inputs: dict, outputs, int_outputs=("status",), params=None, int_params=None,
             mode: int = 0) -> dict:
    """Step the FMU with fmpy's ``FMU2Slave`` (``FMU3Slave`` for FMI 3.0); returns ``{output: values at t}`` (as
    :func:`run_harness`)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmu_path))
    v3 = md.fmiVersion.startswith("3")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(fmu_path))
    cls = FMU3Slave if v3 else FMU2Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="fmpy")
    get_r, set_r = (fmu.getFloat64, fmu.setFloat64) if v3 else (fmu.getReal, fmu.setReal)
    get_i, set_i = (fmu.getInt32, fmu.setInt32) if v3 else (fmu.getInteger, fmu.setInteger)
    t = np.asarray(t, float)
    names_in = list(inputs)
    u = np.column_stack([np.asarray(inputs[n], float) for n in names_in])
    ins = [vr[n] for n in names_in]
    outs, outs_i = [vr[n] for n in outputs], [vr[n] for n in int_outputs]
    res = {n: np.zeros(len(t)) for n in list(outputs) + list(int_outputs)}

    def read(i):
        for n, v in zip(outputs, get_r(outs)):
            res[n][i] = v
        for n, v in zip(int_outputs, get_i(outs_i)):
            res[n][i] = v

    try:
        fmu.instantiate()
        if v3:
            fmu.enterInitializationMode(startTime=float(t[0]))
        else:
            fmu.setupExperiment(startTime=float(t[0]))
            fmu.enterInitializationMode()
        if params:
            set_r([vr[n] for n in params], list(params.values()))
        if int_params:
            set_i([vr[n] for n in int_params], [int(x) for x in int_params.values()])
        set_r(ins, list(u[0]))
        fmu.exitInitializationMode()
        if mode == 0:
            read(0)
        for i in range(len(t)):
            set_r(ins, list(u[i]))
            if mode == 1:
                read(i)
            if i + 1 == len(t):
                break
            fmu.doStep(currentCommunicationPoint=float(t[i]), communicationStepSize=float(t[i + 1] - t[i]))
            if mode == 0:
                read(i + 1)
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return res


def truth_inputs(model, t, *, accel: bool) -> dict:
    """The FMU's inputs from a model's own truth at ``t``: each instrumented blade's flap angle, rate (and
    acceleration), the azimuth and the rotor speed."""
    t = np.asarray(t, float)
    out = {}
    for b in sorted(model.observers):
        beta, bd, bdd = model.flap.state(t, b - 1, accel=accel)
        out[f"beta_{b}"], out[f"beta_dot_{b}"] = beta, bd
        if accel:
            out[f"beta_ddot_{b}"] = bdd
    out["psi"] = np.asarray(model.rotor_speed.psi(t), float)
    out["omega"] = np.asarray(model.rotor_speed.omega(t), float)
    return out
