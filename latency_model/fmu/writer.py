"""An :class:`~latency_model.fmu.spec.FmuSpec` written out: ``modelDescription.xml``, the C sources, the shared
library built with the system C compiler, and the ``.fmu`` archive.

The archive (a zip) holds (FMI 3.0: the fmi3 headers and ``sources/fmi3_stubs.h``, the binary under
``binaries/x86_64-linux/``)::

    modelDescription.xml
    sources/latency_fmu.c            the runtime (one source for both kinds)
    sources/config.h                 this FMU's value references, start values and per-sample pattern
    sources/fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h   (Modelica Association, 2-clause BSD)
    sources/build.sh                 the command that built the binary
    binaries/linux64/<id>.so         when a C compiler was found
    resources/parameters.json        every parameter's value and where it came from
    resources/pattern.csv            sampled kind: the hub's busy time, each blade's sample offset and latency,
                                     per sample of a rev

Deterministic: the same spec gives the same bytes (fixed zip timestamps, a GUID derived from the content; the
binary is the compiler's, which is deterministic for one compiler).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

from latency_model._version import __version__
from latency_model.fileio import atomic_open
from latency_model.fmu.spec import FmuSpec


def _quoteattr(text: str) -> str:
    """``text`` as a quoted XML attribute value, as ``xml.sax.saxutils.quoteattr`` gives it.

    Written out here because importing ``xml.sax`` loads ``urllib`` and ``http.client``
    (about 30 ms on every start of the command line, which imports this module)."""
    text = text.replace("&", "&amp;").replace(">", "&gt;").replace("<", "&lt;")
    text = text.replace("\n", "&#10;").replace("\r", "&#13;").replace("\t", "&#9;")
    if '"' in text:
        if "'" in text:
            return '"' + text.replace('"', "&quot;") + '"'
        return "'" + text + "'"
    return '"' + text + '"'


#: The FMI headers shipped in ``sources/``, by FMI version (the Modelica Association's standard headers).
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
#: The binary's folder in the archive, by FMI version.
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
#: The FMI 3.0 functions the runtime implements; every other one is a stub (:func:`fmi3_stubs`).
FMI3_IMPLEMENTED = ("GetVersion", "SetDebugLogging", "InstantiateCoSimulation", "FreeInstance",
                    "EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset", "GetFloat64",
                    "SetFloat64", "GetInt32", "SetInt32", "DoStep")
#: Compiler flags: no contraction to fused multiply-adds, so the filter's arithmetic is the reference's.
CFLAGS = ("-shared", "-fPIC", "-O2", "-ffp-contract=off", "-std=c99")
_HERE = Path(__file__).resolve().parent
_FIXED_DATE = (2020, 1, 1, 0, 0, 0)


@dataclass(frozen=True, kw_only=True)
class FmuFile:
    """An exported FMU.

    Attributes
    ----------
    path : pathlib.Path
        The ``.fmu`` archive.
    model_identifier : str
    guid : str
    built : bool
        Whether ``binaries/linux64/<id>.so`` is in it.
    build_message : str
        The compiler used, or why there is no binary.
    listing : tuple of str
        The archive's file names.
    """

    path: Path
    model_identifier: str
    guid: str
    built: bool
    build_message: str
    listing: tuple


def _c_double(x: float) -> str:
    return repr(float(x)) if x == x and abs(x) != float("inf") else "0.0"


def config_header(spec: FmuSpec, guid: str) -> str:
    """The C configuration of ``spec`` (``sources/config.h``).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    guid : str
        Its GUID.

    Returns
    -------
    str
        Value references, channel layout, start values and (sampled kind) the per-sample pattern.
    """
    sampled = spec.kind == "sampled"
    nb = len(spec.blades)
    nin = 3 if sampled else 2
    reals = [v for v in spec.variables if v.type == "Real"]
    ints = [v for v in spec.variables if v.type == "Integer"]
    L = [f"/* config.h of {spec.model_identifier}: written by latency_model {__version__}; do not edit. */",
         f'#define MODEL_IDENTIFIER "{spec.model_identifier}"', f'#define MODEL_GUID "{guid}"',
         f"#define KIND_SAMPLED {int(sampled)}", f"#define NB {nb}", f"#define NB_ROTOR {spec.n_rotor_blades}",
         f"#define HAS_MBC {int(spec.has_mbc)}", f"#define SPR {max(spec.samples_per_rev, 1)}",
         f"#define NIN_BLADE {nin}", f"#define NREAL {len(reals)}", f"#define NINT {len(ints)}",
         "#define CH_BETA(j) (NIN_BLADE * (j))", "#define CH_BDOT(j) (NIN_BLADE * (j) + 1)",
         "#define CH_BDDOT(j) (NIN_BLADE * (j) + 2)", "#define CH_PSI (NIN_BLADE * NB)",
         "#define CH_OMEGA (CH_PSI + 1)"]
    if not sampled and spec.has_mbc:
        L += ["#define CH_B0 (CH_PSI + 2)", "#define CH_B1C (CH_PSI + 3)", "#define CH_B1S (CH_PSI + 4)",
              "#define CH_BD (CH_PSI + 5)", "#define NCH (CH_PSI + 6)"]
    else:
        L.append("#define NCH (CH_PSI + 2)")
    for v in spec.variables:
        if v.define:
            L.append(f"#define {v.define} {v.vr}  /* {v.name} */")
    if not any(v.define == "VI_HERMITE" for v in ints):
        raise ValueError("an FMU spec needs the Integer parameter 'interpolation'")
    L.append("static const double REAL_START[NREAL] = {"
             + ", ".join(_c_double(v.start if v.start is not None else 0.0) for v in reals) + "};")
    L.append("static const int INT_START[NINT] = {"
             + ", ".join(str(int(v.start or 0)) for v in ints) + "};")
    if sampled:
        for name, arr in (("SAMPLE_OFFSET_S", spec.sample_offset_s), ("LATENCY_S", spec.latency_s)):
            rows = ["{" + ", ".join(_c_double(x) for x in row) + "}" for row in arr]
            L.append(f"static const double {name}[NB][SPR] = {{\n    " + ",\n    ".join(rows) + "};")
        L.append("static const double HUB_BUSY_S[SPR] = {" + ", ".join(_c_double(x) for x in spec.hub_busy_s) + "};")
        L.append("static const double FRAME_OFFSET_S[SPR] = {"
                 + ", ".join(_c_double(x) for x in spec.sample_offset_s.max(axis=0)) + "};")
    else:
        ch, vr, herm = [], [], []
        out = {v.name: v.vr for v in spec.outputs if v.type == "Real"}
        for j, b in enumerate(spec.blades):
            ch += [f"CH_BETA({j})", f"CH_BDOT({j})"]
            vr += [out[f"beta_hat_{b}"], out[f"beta_dot_hat_{b}"]]
            herm += [1, 0]
        if spec.has_mbc:
            ch.append("CH_B0")
            vr.append(out["beta0_hat"])
            herm.append(0)
            if "betad_hat" in out:
                ch.append("CH_BD")
                vr.append(out["betad_hat"])
                herm.append(0)
        L += [f"#define NOUT_LAG {len(ch)}",
              f"static const int LAG_CH[NOUT_LAG] = {{{', '.join(ch)}}};",
              f"static const int LAG_VR[NOUT_LAG] = {{{', '.join(map(str, vr))}}};",
              f"static const int LAG_HERM[NOUT_LAG] = {{{', '.join(map(str, herm))}}};"]
    return "\n".join(L) + "\n"


_BASE_UNITS = {"rad": 'rad="1"', "rad/s": 'rad="1" s="-1"', "rad/s2": 'rad="1" s="-2"', "s": 's="1"',
               "Hz": 's="-1"', "1/min": 's="-1" factor="0.016666666666666666"', "1": ""}


def _base_unit(unit: str) -> str:
    attrs = _BASE_UNITS[unit]
    return f"<BaseUnit {attrs}/>" if attrs else "<BaseUnit/>"


def _xml_number(x) -> str:
    return repr(float(x)) if isinstance(x, float) else str(x)


def model_description(spec: FmuSpec, guid: str) -> str:
    """``modelDescription.xml`` of ``spec`` (FMI 2.0, co-simulation).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    guid : str
        Its GUID.

    Returns
    -------
    str
        The XML text (UTF-8).
    """
    units = sorted({v.unit for v in spec.variables if v.unit})
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<fmiModelDescription fmiVersion="2.0" modelName={_quoteattr(spec.model_name)} guid="{guid}"',
         f'  description={_quoteattr(spec.description)}',
         f'  generationTool="latency_model {__version__}" variableNamingConvention="flat" '
         'numberOfEventIndicators="0">',
         f'  <CoSimulation modelIdentifier="{spec.model_identifier}" canHandleVariableCommunicationStepSize="true"'
         ' canInterpolateInputs="true" maxOutputDerivativeOrder="0" canGetAndSetFMUstate="false"'
         ' canSerializeFMUstate="false" providesDirectionalDerivative="false">',
         '    <SourceFiles>', '      <File name="latency_fmu.c"/>', '    </SourceFiles>',
         '  </CoSimulation>', '  <UnitDefinitions>']
    for u in units:
        L.append(f'    <Unit name={_quoteattr(u)}>{_base_unit(u)}</Unit>')
    L += ['  </UnitDefinitions>', '  <DefaultExperiment startTime="0.0" stepSize="0.001"/>', '  <ModelVariables>']
    index = {}
    for i, v in enumerate(spec.variables, start=1):
        index[v.name] = i
        attrs = (f'name={_quoteattr(v.name)} valueReference="{v.vr}" causality="{v.causality}" '
                 f'variability="{v.variability}"')
        if v.causality == "parameter":
            attrs += ' initial="exact"'
        elif v.causality == "output":
            attrs += ' initial="calculated"'
        attrs += f" description={_quoteattr(v.description)}"
        inner = v.type
        if v.unit:
            inner += f' unit={_quoteattr(v.unit)}'
        if v.start is not None:
            inner += f' start="{_xml_number(v.start)}"'
        L.append(f"    <!-- {i} --><ScalarVariable {attrs}><{inner}/></ScalarVariable>")
    L += ['  </ModelVariables>', '  <ModelStructure>', '    <Outputs>']
    outs = [index[v.name] for v in spec.outputs]
    L += [f'      <Unknown index="{i}"/>' for i in outs]
    L += ['    </Outputs>', '    <InitialUnknowns>']
    L += [f'      <Unknown index="{i}"/>' for i in outs]
    L += ['    </InitialUnknowns>', '  </ModelStructure>', '</fmiModelDescription>']
    return "\n".join(L) + "\n"


def fmi3_stubs() -> str:
    """``sources/fmi3_stubs.h``: every FMI 3.0 function the runtime does not implement, returning ``fmi3Error``
    (or NULL), with the prototypes of the standard's ``fmi3FunctionTypes.h``.

    Returns
    -------
    str
        C definitions.
    """
    text = (_HERE / "include" / "fmi3FunctionTypes.h").read_text()
    out = ["/* fmi3_stubs.h: the FMI 3.0 functions this FMU does not provide (written by latency_model from the "
           "standard's fmi3FunctionTypes.h). */"]
    for ret, name, args in re.findall(r"typedef\s+(fmi3Status|fmi3Instance|void|const char\*)\s+fmi3(\w+)TYPE\s*"
                                      r"\(([^;]*?)\);", text, flags=re.S):
        if name in FMI3_IMPLEMENTED:
            continue
        args = " ".join(args.split())
        names = [a.split()[-1].strip("*[]").split("[")[0] for a in args.split(",") if a.strip() not in ("", "void")]
        body = " ".join(f"(void){n};" for n in names)
        value = {"fmi3Status": " return fmi3Error;", "fmi3Instance": " return NULL;", "void": "",
                 "const char*": ' return "";'}[ret]
        out.append(f"{ret} fmi3{name}({args}) {{ {body}{value} }}")
    return "\n".join(out) + "\n"


def model_description_3(spec: FmuSpec, guid: str) -> str:
    """``modelDescription.xml`` of ``spec`` for FMI 3.0 (co-simulation; value references unique over all types:
    the Int32 ones after the Float64 ones).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    guid : str
        Its instantiation token.

    Returns
    -------
    str
        The XML text (UTF-8).
    """
    n_real = sum(v.type == "Real" for v in spec.variables)
    units = sorted({v.unit for v in spec.variables if v.unit})
    L = ['<?xml version="1.0" encoding="UTF-8"?>',
         f'<fmiModelDescription fmiVersion="3.0" modelName={_quoteattr(spec.model_name)} instantiationToken="{guid}"',
         f'  description={_quoteattr(spec.description)}',
         f'  generationTool="latency_model {__version__}" variableNamingConvention="flat">',
         f'  <CoSimulation modelIdentifier="{spec.model_identifier}" canHandleVariableCommunicationStepSize="true"'
         ' canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false"'
         ' hasEventMode="false" maxOutputDerivativeOrder="0"/>', '  <UnitDefinitions>']
    for u in units:
        L.append(f'    <Unit name={_quoteattr(u)}>{_base_unit(u)}</Unit>')
    n_int = sum(v.type == "Integer" for v in spec.variables)
    L += ['  </UnitDefinitions>', '  <DefaultExperiment startTime="0.0" stepSize="0.001"/>', '  <ModelVariables>',
          f'    <Float64 name="time" valueReference="{n_real + n_int}" causality="independent" '
          'variability="continuous" description="simulation time" unit="s"/>']
    outs = []
    for v in spec.variables:
        vr = v.vr if v.type == "Real" else n_real + v.vr
        tag = "Float64" if v.type == "Real" else "Int32"
        attrs = (f'name={_quoteattr(v.name)} valueReference="{vr}" causality="{v.causality}" '
                 f'variability="{v.variability}"')
        if v.causality == "parameter":
            attrs += ' initial="exact"'
        elif v.causality == "output":
            attrs += ' initial="calculated"'
            outs.append(vr)
        attrs += f" description={_quoteattr(v.description)}"
        if v.unit:
            attrs += f' unit={_quoteattr(v.unit)}'
        if v.start is not None:
            attrs += f' start="{_xml_number(v.start)}"'
        L.append(f"    <{tag} {attrs}/>")
    L += ['  </ModelVariables>', '  <ModelStructure>']
    L += [f'    <Output valueReference="{vr}"/>' for vr in outs]
    L += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in outs]
    L += ['  </ModelStructure>', '</fmiModelDescription>']
    return "\n".join(L) + "\n"


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set and found, else ``cc`` or ``gcc`` on the path; None without one."""
    cc = os.environ.get("CC")
    for name in ([cc] if cc else []) + ["cc", "gcc"]:
        path = shutil.which(name)
        if path:
            return path
    return None


def build_library(src_dir: Path, out_path: Path, compiler: str, *, fmi_version: int = 2) -> tuple[bool, str]:
    """Compile ``src_dir/latency_fmu.c`` into the shared library ``out_path``.

    Parameters
    ----------
    src_dir : Path
        The ``sources/`` directory (with ``config.h`` and the FMI headers).
    out_path : Path
        The ``.so`` to write.
    compiler : str
        The C compiler's path.
    fmi_version : {2, 3}
        The FMI API to compile (3: ``-DFMI3``).

    Returns
    -------
    (ok, message) : tuple of bool and str
        Whether it built; the command, or the compiler's first error lines.
    """
    flags = [*CFLAGS] + (["-DFMI3"] if fmi_version == 3 else [])
    cmd = [compiler, *flags, "-I", str(src_dir), str(src_dir / "latency_fmu.c"), "-o", str(out_path), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as err:
        return False, f"{compiler}: {err}"
    if proc.returncode != 0:
        return False, f"{compiler} failed: " + " | ".join(proc.stderr.strip().splitlines()[:6])
    return True, f"built with {compiler} {' '.join(flags)}"


def _guid(spec: FmuSpec) -> str:
    h = hashlib.sha256()
    h.update(json.dumps(spec.provenance, sort_keys=True, default=str).encode())
    h.update(repr([(v.name, v.vr, v.type, v.causality, v.start) for v in spec.variables]).encode())
    h.update((_HERE / "runtime.c").read_bytes())
    return "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"


def _parameters_json(spec: FmuSpec) -> str:
    data = {"model_identifier": spec.model_identifier, "kind": spec.kind, "blades": list(spec.blades),
            "parameters": {v.name: {"value": v.start, "unit": v.unit, "description": v.description}
                           for v in spec.parameters},
            "inputs": [v.name for v in spec.inputs], "outputs": [v.name for v in spec.outputs],
            "provenance": spec.provenance}
    return json.dumps(data, indent=2, sort_keys=False, default=float) + "\n"


def _pattern_csv(spec: FmuSpec) -> str:
    head = ["k_in_rev", "hub_busy_s"] + [f"{w}_{b}_s" for b in spec.blades for w in ("sample_offset", "latency")]
    rows = [",".join(head)]
    for k in range(spec.samples_per_rev):
        vals = [str(k), repr(float(spec.hub_busy_s[k]))]
        for i in range(len(spec.blades)):
            vals += [repr(float(spec.sample_offset_s[i, k])), repr(float(spec.latency_s[i, k]))]
        rows.append(",".join(vals))
    return "\n".join(rows) + "\n"


def write_fmu(spec: FmuSpec, out_dir, *, build: bool = True, compiler: str | None = None,
              fmi_version: int = 2) -> FmuFile:
    """Write ``<out_dir>/<model_identifier>.fmu`` (FMI 3.0: ``<model_identifier>_fmi3.fmu``).

    Parameters
    ----------
    spec : FmuSpec
        The FMU.
    out_dir : str or path-like
        Directory, created if missing.
    build : bool
        Build the binary (``binaries/linux64/<id>.so``) with the system C compiler; False: sources only.
    compiler : str, optional
        The compiler (default :func:`find_compiler`).
    fmi_version : {2, 3}
        FMI 2.0 (default) or 3.0 co-simulation.

    Returns
    -------
    FmuFile
        The archive, whether it holds a binary and why not.
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version = {fmi_version!r}: allowed 2, 3")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    guid = _guid(spec)
    mid = spec.model_identifier
    xml = model_description(spec, guid) if fmi_version == 2 else model_description_3(spec, guid)
    files = {"modelDescription.xml": xml.encode(),
             "sources/latency_fmu.c": (_HERE / "runtime.c").read_bytes(),
             "sources/config.h": config_header(spec, guid).encode()}
    for h in HEADERS[fmi_version]:
        files[f"sources/{h}"] = (_HERE / "include" / h).read_bytes()
    if fmi_version == 3:
        files["sources/fmi3_stubs.h"] = fmi3_stubs().encode()
    flags = " ".join(CFLAGS) + (" -DFMI3" if fmi_version == 3 else "")
    files["sources/build.sh"] = ("#!/bin/sh\n# Build the binary of this FMU for another platform (any C99 compiler)."
                                 f"\ncc {flags} -I. latency_fmu.c -o {mid}.so -lm\n").encode()
    files["resources/parameters.json"] = _parameters_json(spec).encode()
    if spec.kind == "sampled":
        files["resources/pattern.csv"] = _pattern_csv(spec).encode()
    built, message = False, "not built (--no-build): sources only"
    if build:
        cc = compiler or find_compiler()
        if cc is None:
            message = ("no C compiler found (set CC, or install gcc): the FMU holds sources only; build it with "
                       "sources/build.sh")
        else:
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / "sources"
                src.mkdir()
                for name, data in files.items():
                    if name.startswith("sources/"):
                        (src / name.split("/", 1)[1]).write_bytes(data)
                so = Path(tmp) / f"{mid}.so"
                built, message = build_library(src, so, cc, fmi_version=fmi_version)
                if built:
                    files[f"binaries/{PLATFORM[fmi_version]}/{mid}.so"] = so.read_bytes()
                else:
                    message += "; the FMU holds sources only"
    path = out / (f"{mid}.fmu" if fmi_version == 2 else f"{mid}_fmi3.fmu")
    with atomic_open(path, "wb") as f:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name in sorted(files, key=lambda n: (n != "modelDescription.xml", n)):
                info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.endswith((".so", ".sh")) else 0o644) << 16
                z.writestr(info, files[name])
    listing = tuple(sorted(files, key=lambda n: (n != "modelDescription.xml", n)))
    return FmuFile(path=path, model_identifier=mid, guid=guid, built=built, build_message=message,
                   listing=listing)
