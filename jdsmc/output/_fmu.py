r"""The exported controller as an FMI 2.0 co-simulation FMU (docs/export.md, "Use it in your simulation").

An FMU is a zip that any FMI importer (Simulink, Dymola, OpenModelica, fmpy, ...) loads:
``modelDescription.xml`` (the variables, their units and the default step), ``sources/`` (the C
controller of :func:`~jdsmc.output.export_c` and the FMI interface ``fmi2_slave.c``, compiled as one
unit through ``jdsmc_fmu.c``) and ``binaries/<platform>/<modelIdentifier>.so``, compiled here with the
system C compiler (``-std=c99 -O2 -ffp-contract=off``, as the C export is checked) against the FMI 2.0
headers that fmpy ships. Two FMUs, as the C export has two builds: ``jdsmc_controller.fmu`` (float,
the flight build) and ``jdsmc_controller_double.fmu`` (``-DJDSMC_DOUBLE``).

The variables: inputs ``alpha`` (deg), ``omega`` (deg/s), ``r`` (deg), ``rd`` (deg/s) and, for a gain
schedule in Q, ``q_pa`` (Pa); outputs ``u`` (deg, the law's output, golden.csv's ``u``),
``u_applied`` (deg, after the limiter: what the actuator is sent) and ``held`` (samples not flown,
``jdsmc_held``); fixed parameters ``T`` (s) and the gains (a schedule's as ``knot<i>.<name>``), at
their exported values, which the FMU refuses to change (they are compiled in). ``fmi2DoStep(t, h)``
runs ``h / T`` controller steps on the inputs set before it and refuses an ``h`` that is not a whole
number of samples (``fmi2Error``, logged): so an importer that reads ``u`` after the step it set the
measurement for gets the sample's command, as a flight computer sends it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
import platform
import shutil
import subprocess
import tempfile
import zipfile
from importlib import metadata
from pathlib import Path
from xml.sax.saxutils import quoteattr

from jdsmc.common._errors import ConfigError
from jdsmc.common._results import Result
from jdsmc.output._c_names import PREFIX, c_files, prefixed
from jdsmc.output._export import CExport, export_c_texts
from jdsmc.output._io import atomic_path
from jdsmc.sim._schedule import LOG_Q, schedule_json

__all__ = ["export_fmu", "FmuExport", "FMU_FLOAT", "FMU_DOUBLE", "fmi_headers"]

#: The two FMUs' model identifiers (their binaries' names): the float build and the double build.
FMU_FLOAT, FMU_DOUBLE = "jdsmc_controller", "jdsmc_controller_double"
SLAVE = "fmi2_slave.c"
UNITY = "jdsmc_fmu.c"
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-shared", "-fPIC")
#: FMI 2.0's binary folders: linux64 is x86-64 only (an aarch64 build has no standard folder there)
_PLATFORMS = {("Linux", "x86_64"): ("linux64", ".so"), ("Darwin", "x86_64"): ("darwin64", ".dylib"), ("Darwin", "arm64"): ("darwin64", ".dylib")}
_UNITS = """  <UnitDefinitions>
    <Unit name="deg"><BaseUnit rad="1" factor="0.017453292519943295"/></Unit>
    <Unit name="deg/s"><BaseUnit s="-1" rad="1" factor="0.017453292519943295"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/></Unit>
  </UnitDefinitions>"""


@dataclasses.dataclass(frozen=True)
class FmuExport(Result):
    """What :func:`export_fmu` wrote: the C export it wraps and the FMUs (``export.json``'s ``fmu``
    is :meth:`to_json`, without the C export, which has its own key)."""

    c: CExport
    fmus: tuple[str, ...]  # file names in the output directory: float, then double
    fmi_version: str
    platform: str  # the FMU's binaries/<platform>
    compiler: str
    guid: dict  # model identifier -> guid

    def _items(self):
        return iter({"fmus": list(self.fmus), "fmi_version": self.fmi_version, "platform": self.platform, "compiler": self.compiler,
                     "guid": self.guid}.items())


def fmi_headers() -> Path:
    """The FMI 2.0 C headers (``fmi2Functions.h``, ...) as fmpy ships them.

    Raises:
        ConfigError: fmpy is not installed (the ``fmu`` extra)."""
    try:
        import fmpy  # optional: the FMU needs its headers, the rest of jdsmc does not
    except ImportError:
        raise ConfigError("export --fmu: the FMU is compiled against the FMI headers that fmpy ships, and fmpy is not installed;"
                          " install it with: pip install 'jdsmc[fmu]'") from None
    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise ConfigError(f"export --fmu: fmpy {getattr(fmpy, '__version__', '?')} has no FMI 2.0 headers at {d}; install fmpy >= 0.3.20")
    return d


def _variables(law, params, schedule, T) -> tuple[list[tuple], list[tuple[str, float]]]:
    """The FMU's Real variables ``(name, vr, causality, unit, description)`` and its gains ``(name, value)``."""
    q = schedule is not None and schedule.variable == LOG_Q
    io = [("alpha", 0, "input", "deg", "measured angle of attack"), ("omega", 1, "input", "deg/s", "measured pitch rate"),
          ("r", 2, "input", "deg", "commanded angle of attack"), ("rd", 3, "input", "deg/s", "rate of the command")]
    if q:
        io.append(("q_pa", 4, "input", "Pa", "measured dynamic pressure: the gain schedule's variable"))
    io += [("u", 5, "output", "deg", "the law's output (golden.csv's u)"),
           ("u_applied", 6, "output", "deg", "the limiter's output: what the actuator is sent")]
    if schedule is None:
        gains = list(law.as_dict(params).items())
    else:
        gains = [(f"knot{i}.{k}", v) for i, row in enumerate(schedule_json(law, schedule, T)["knots"]) for k, v in row.items()]
    return io, [(k, float(v)) for k, v in gains]


def model_description(law, params, schedule, T, model_id: str, guid: str, stop_time: float, double: bool) -> str:
    """``modelDescription.xml`` of one FMU (FMI 2.0, co-simulation; module docstring)."""
    io, gains = _variables(law, params, schedule, T)
    rows, index = [], {}
    for name, vr, causality, unit, what in io:
        index[name] = len(rows) + 1
        start = ' start="0"' if causality == "input" else ""
        var = "continuous" if causality == "input" else "discrete"
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" variability="{var}"'
                    f' description={quoteattr(what)}><Real unit="{unit}"{start}/></ScalarVariable>')
    index["held"] = len(rows) + 1
    rows.append('    <ScalarVariable name="held" valueReference="0" causality="output" variability="discrete"'
                ' description="samples not flown: an input not finite, or one that made the output so (jdsmc_held)"><Integer/></ScalarVariable>')
    rows.append(f'    <ScalarVariable name="T" valueReference="7" causality="parameter" variability="fixed" initial="exact"'
                f' description="the controller\'s sample time (compiled in)"><Real unit="s" start="{float(T)!r}"/></ScalarVariable>')
    for i, (name, v) in enumerate(gains):
        rows.append(f'    <ScalarVariable name={quoteattr(name)} valueReference="{100 + i}" causality="parameter" variability="fixed"'
                    f' initial="exact" description={quoteattr(f"{law.name} gain {name} (compiled in: re-export to change it)")}>'
                    f'<Real start="{v!r}"/></ScalarVariable>')
    inputs = " ".join(str(index[n]) for n, _, c, _, _ in io if c == "input")
    outs = [index["u"], index["u_applied"], index["held"]]
    structure = "\n".join(f'      <Unknown index="{i}" dependencies="{inputs}"/>' for i in outs)
    initial = "\n".join(f'      <Unknown index="{i}" dependencies=""/>' for i in outs)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{model_id}" guid="{guid}"
  description={quoteattr(f"the tuned {law.name} law of jdsmc ({'double' if double else 'float'} build), switching {law.switching}")}
  generationTool="jdsmc {_jdsmc_version()}" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="{model_id}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
    canNotUseMemoryManagementFunctions="true">
    <SourceFiles><File name="{UNITY}"/></SourceFiles>
  </CoSimulation>
{_UNITS}
  <LogCategories>
    <Category name="logStatusWarning" description="a held sample"/>
    <Category name="logStatusError" description="a refused call"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="{stop_time!r}" stepSize="{float(T)!r}"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{structure}
    </Outputs>
    <InitialUnknowns>
{initial}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def unity_source(law, params, schedule, T, guid: str, double: bool, prefix: str = PREFIX) -> str:
    """``jdsmc_fmu.c``: the FMU's one compilation unit (the controller and the FMI interface)."""
    _, gains = _variables(law, params, schedule, T)
    values = ", ".join(repr(v) for _, v in gains) or "0"
    names = ", ".join(f'"{k}"' for k, _ in gains) or '""'
    q = int(schedule is not None and schedule.variable == LOG_Q)
    return f"""/* jdsmc_fmu.c: the FMU's one compilation unit (docs/export.md). Generated; do not edit. */
{'#define JDSMC_DOUBLE' if double else '/* float build: jdsmc_real is float */'}
#define JD_FMU_GUID "{guid}"
#define JD_FMU_T {float(T)!r}
#define JD_FMU_Q_INPUT {q}
#define JD_FMU_NPAR {len(gains)}
static const double JD_FMU_PAR[] = {{{values}}};
static const char *const JD_FMU_PAR_NAME[] = {{{names}}};
#include "{c_files(prefix)[1]}"
#include "{SLAVE}"
"""


def export_fmu(scn, law, params, out_dir, *, golden_command: int = 0, schedule=None, overwrite: bool = False,
               cc: str | None = None, prefix: str = PREFIX) -> FmuExport:
    """Write the C export (:func:`~jdsmc.output.export_c`) and its two FMUs, ``jdsmc_controller.fmu``
    (float) and ``jdsmc_controller_double.fmu``, into ``out_dir`` (module docstring).

    Args:
        scn, law, params, golden_command, schedule, overwrite, prefix: as for :func:`~jdsmc.output.export_c`.
        out_dir: where to write (created).
        cc: the C compiler (default: ``$CC``, else ``cc``, else ``gcc``).

    Returns:
        An :class:`FmuExport`.

    Raises:
        ConfigError: what :func:`~jdsmc.output.export_c` refuses; fmpy (the FMI headers) missing; no C
            compiler; a platform with no FMI binary folder; a compile error (its first lines)."""
    where = _PLATFORMS.get((platform.system(), platform.machine()))
    if where is None:
        raise ConfigError(f"export --fmu: no FMI 2.0 binary folder for {platform.system()} {platform.machine()} here (built: Linux"
                          " x86-64 and macOS); export the C (without --fmu) and compile jdsmc_controller.c into your importer")
    headers = fmi_headers()
    compiler = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not compiler or not shutil.which(compiler):
        raise ConfigError(f"export --fmu: no C compiler ({compiler or 'cc, gcc'} not found); install one or set CC")
    info, texts = export_c_texts(scn, law, params, out_dir, golden_command=golden_command, schedule=schedule, overwrite=overwrite,
                                 prefix=prefix)
    out = Path(out_dir)
    sources = {**texts, SLAVE: prefixed((Path(__file__).parent / SLAVE).read_text(encoding="utf-8"), prefix)}
    digest = hashlib.sha256("".join(sources.values()).encode()).hexdigest()
    guids, files = {}, []
    stop = float(scn.horizon)
    for model_id, double in ((FMU_FLOAT, False), (FMU_DOUBLE, True)):
        h = digest[:8] + ("d" if double else "f") + digest[9:32]
        guid = "{" + f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"
        guids[model_id] = guid
        files.append(model_id + ".fmu")
        with tempfile.TemporaryDirectory(prefix="jdsmc-fmu-") as tmp:
            src = Path(tmp) / "sources"
            src.mkdir()
            for name, text in {**sources, UNITY: unity_source(law, params, schedule, scn.T, guid, double, prefix)}.items():
                (src / name).write_text(text, encoding="utf-8")
            binary = Path(tmp) / "binaries" / where[0] / (model_id + where[1])
            binary.parent.mkdir(parents=True)
            r = subprocess.run([compiler, *CFLAGS, f"-I{headers}", f"-I{src}", str(src / UNITY), "-lm", "-o", str(binary)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                first = "\n".join((r.stderr or r.stdout).strip().splitlines()[:8])
                raise ConfigError(f"export --fmu: {compiler} could not build {model_id}{where[1]}:\n{first}")
            xml = model_description(law, params, schedule, scn.T, model_id, guid, stop, double)
            data = _zip(xml, src, binary, Path(tmp))
        with atomic_path(out / files[-1]) as part:
            Path(part).write_bytes(data)
    return FmuExport(c=info, fmus=tuple(files), fmi_version="2.0", platform=where[0], compiler=_version(compiler), guid=guids)


def _zip(xml: str, src: Path, binary: Path, root: Path) -> bytes:
    """The FMU's bytes: ``modelDescription.xml``, ``sources/`` and the binary, at fixed timestamps (the
    same inputs give the same file)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        def add(name: str, data: bytes) -> None:
            z.writestr(zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0)), data, zipfile.ZIP_DEFLATED)

        add("modelDescription.xml", xml.encode())
        for p in sorted(src.iterdir()):
            add(f"sources/{p.name}", p.read_bytes())
        add(binary.relative_to(root).as_posix(), binary.read_bytes())
    return buf.getvalue()


def _jdsmc_version() -> str:
    try:
        return metadata.version("jdsmc")
    except metadata.PackageNotFoundError:  # a checkout on the path, not installed
        return "0+unknown"


def _version(compiler: str) -> str:
    """The compiler's first ``--version`` line (what built the binaries)."""
    try:
        r = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30)
        return (r.stdout.splitlines() or [compiler])[0].strip()
    except (OSError, subprocess.SubprocessError):
        return compiler
