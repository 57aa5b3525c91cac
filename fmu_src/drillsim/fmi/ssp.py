"""SSP files (System Structure and Parameterization 1.0): write, read, and the standard systems.

An ``.ssp`` is a zip with ``SystemStructure.ssd`` (components, connectors, connections,
parameter bindings, default experiment) and the FMUs under ``resources/``. The files written
here run unchanged in four masters (docs/fmu_hosts.md):

- ``drillsim cosim`` (:func:`drillsim.fmi.cosim.run_system`, Gauss–Seidel);
- OMSimulator 2.1.3 (fixed-step master, Jacobi). It reads the system-level parameter set
  and needs the ``org.openmodelica`` annotation of the system that selects its fixed-step
  master (``oms:FixedStepMaster``, step = the default experiment's);
- fmpy's ``simulate_ssp`` (Jacobi). It ignores the SSD's parameter bindings: pass the
  parameter set, ``simulate_ssp(path, parameter_set=read_ssv(path,
  resource=PARAMETER_SET))``;
- libcosim (``libcosimpy``, Jacobi), which needs ``startElement``/``endElement`` on every
  connection, a type element on every connector, and reads the step size from the Open
  Simulation Platform annotation of the default experiment.

**Parameters.** One parameter set, ``resources/parameters.ssv`` (``PARAMETER_SET``, names
``Component.variable``), bound at the system level: drillsim, OMSimulator and fmpy read it.
libcosim reads bindings on components only (and no ``prefix``), so each component also
carries its share inline, in a set of the same name, ``parameters`` (same values; a master
that picks one named set, such as ecos, finds all of them).

**String parameters** (``DrillString.case``, ``Schedule.table``) are in no binding: fmpy
0.3.32 cannot set them and OMSimulator 2.1.3 does not read them (it logs an error for a
String in an SSV or inline set). Portable way: a component with String parameters gets its
own copy of the FMU inside the SSP whose defaults file carries them
(:func:`fmu_with_defaults`, read by drillsim's FMUs at instantiation), so every master runs
the same case and schedule. :func:`read_ssp` reads them back from the FMU copies, so
``drillsim cosim --replace`` hands them to a replacement (the lumped plant gets
``DrillString.case``).

Only connected variables are declared as connectors (fmpy requires every declared input to be
connected); String variables are never connectors (fmpy supports none), only parameters.
"""

from __future__ import annotations

import math
import warnings
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any, NamedTuple
from xml.etree import ElementTree as ET

from drillsim.errors import DrillsimError

__all__ = [
    "PARAMETER_SET",
    "Connection",
    "System",
    "read_ssp",
    "standard_systems",
    "tool_face_timing",
    "write_ssp",
]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
#: The defaults file of drillsim's FMUs (build_fmu.py), inside an FMU.
DEFAULTS_MEMBER = "resources/drillsim_fmu_defaults.json"
#: The parameter set (names ``component.variable``) inside every SSP written here.
PARAMETER_SET = "resources/parameters.ssv"
#: Name of that set (the system's and each component's inline share of it).
PARAMETER_SET_NAME = "parameters"
OSP_ANNOTATION = "com.opensimulationplatform"
OMS_ANNOTATION = "org.openmodelica"
SSV_MIME = "application/x-ssp-parameter-set"
FMU_MIME = "application/x-fmu-sharedlibrary"
TYPES = ("Real", "Integer", "Boolean", "String")

Value = float | int | bool | str


class Connection(NamedTuple):
    """``src_comp.src_var`` (an output) drives ``dst_comp.dst_var`` (an input)."""

    src_comp: str
    src_var: str
    dst_comp: str
    dst_var: str

    def __str__(self) -> str:
        return f"{self.src_comp}.{self.src_var} -> {self.dst_comp}.{self.dst_var}"


@dataclass
class System:
    """What an SSP file says: the parts a master needs."""

    name: str
    #: component name → path of its FMU inside the SSP (e.g. ``resources/HoistPI.fmu``)
    components: dict[str, str]
    connections: list[Connection]
    #: ``component.variable`` → value (float, int, bool or str, by the SSV type element)
    parameters: dict[str, Value]
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    description: str = ""
    path: Path | None = None
    #: ``component.variable`` → SSV type ("Real", "Integer", "Boolean", "String")
    parameter_types: dict[str, str] = field(default_factory=dict)

    def component_parameters(self, component: str) -> dict[str, Value]:
        """Parameters of one component, keyed by variable name."""
        prefix = component + "."
        return {k[len(prefix):]: v for k, v in self.parameters.items() if k.startswith(prefix)}


# --------------------------------------------------------------------------- helpers


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def split_name(qualified: str, what: str = "name") -> tuple[str, str]:
    """``"comp.var"`` → ``("comp", "var")`` (split at the first dot; variables may hold dots)."""
    comp, dot, var = str(qualified).partition(".")
    if not dot or not comp or not var:
        raise DrillsimError(f"{what} {qualified!r} must be COMPONENT.VARIABLE")
    return comp, var


def _model_variables(fmu: Path) -> dict[str, Any]:
    """Variables of an FMU's modelDescription.xml by name (fmpy objects)."""
    from fmpy import read_model_description

    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions for broken files
        raise DrillsimError(f"cannot read modelDescription.xml: {exc}", str(fmu)) from None
    return {v.name: v for v in md.modelVariables}


def _format_value(value: Value, kind: str) -> str:
    if kind == "Real":
        x = float(value)
        if math.isnan(x):
            return "NaN"
        if math.isinf(x):
            return "INF" if x > 0 else "-INF"
        return repr(x)
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        if isinstance(value, str):
            return "true" if value.strip().lower() in ("1", "true") else "false"
        return "true" if value else "false"
    return str(value)


def parse_value(text: str, kind: str) -> Value:
    """An SSV/FMI value string of a type → Python value."""
    if kind == "Real":
        t = text.strip()
        low = t.lower()
        if low in ("inf", "+inf"):
            return math.inf
        if low == "-inf":
            return -math.inf
        return float(t)
    if kind in ("Integer", "Enumeration"):
        return int(text.strip())
    if kind == "Boolean":
        low = text.strip().lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean: {text!r}")
    return text


def _value_type(value: Value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    return "String"


def _parameter_set(name: str, values: Mapping[str, tuple[str, Value]]) -> ET.Element:
    ps = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(ps, _q("ssv", "Parameters"))
    for pname, (kind, value) in values.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", kind), {"value": _format_value(value, kind)})
    return ps


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


# --------------------------------------------------------------------------- writing


def fmu_with_defaults(fmu: Path, defaults: Mapping[str, Any]) -> bytes:
    """A copy of an FMU whose ``resources/drillsim_fmu_defaults.json`` also holds ``defaults``
    for its model (drillsim's FMUs read it at instantiation; other FMUs ignore the file)."""
    import io
    import json

    with zipfile.ZipFile(fmu) as src:
        md = ET.fromstring(src.read("modelDescription.xml"))
        model = md.get("modelName", "")
        name = DEFAULTS_MEMBER
        try:
            data = json.loads(src.read(name).decode("utf-8"))
        except (KeyError, ValueError):
            data = {}
        data.setdefault(model, {}).update(defaults)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                if item.filename != name:
                    dst.writestr(item, src.read(item.filename))
            dst.writestr(name, json.dumps(data, indent=1))
    return buf.getvalue()


def write_ssp(
    path: str | Path,
    components: Mapping[str, str | Path],
    connections: Iterable[Sequence[str]],
    parameters: Mapping[str, Value] | None = None,
    start_time: float = 0.0,
    stop_time: float | None = None,
    step: float | None = 0.01,
    *,
    resources: Mapping[str, str | Path | bytes] | None = None,
    name: str | None = None,
    description: str = "",
    check: bool = True,
) -> Path:
    """Write an SSP: ``components`` (name → FMU file), ``connections`` ((src_comp, src_var,
    dst_comp, dst_var), output → input), ``parameters`` (``"comp.var"`` → value), the default
    experiment (``start_time``, ``stop_time``, communication ``step`` [s]).

    ``resources`` (file name → path or bytes) adds files under ``resources/`` in the zip.
    Types of connectors and parameters come from the FMUs' model descriptions. With ``check``
    (default) an unknown component or variable in a connection, a connection that is not
    output → input, an input driven twice, a parameter of an unknown component or on an
    output is a DrillsimError naming it; a parameter the component's FMU has no variable for
    (a replacement controller without ``ti``) is skipped with a warning, as ``drillsim cosim
    --replace`` does. ``check=False`` writes what it is given (for tests of other masters'
    error handling).

    Each connection gets ``startElement``/``endElement``; parameters go into the system's one
    parameter set ``resources/parameters.ssv`` and each component's share inline (see the
    module docstring); the system gets OMSimulator's fixed-step master annotation and the
    default experiment the Open Simulation Platform's. Written atomically; returns the path.
    """
    from drillsim.timeseries import atomic_write

    out = Path(path)
    conns = [Connection(*map(str, c)) for c in connections]
    params = dict(parameters or {})
    if not components:
        raise DrillsimError("an SSP needs at least one component", str(out))
    fmus = {str(n): Path(p) for n, p in components.items()}
    for comp, fmu in fmus.items():
        if "." in comp or not comp:
            raise DrillsimError(f"component name {comp!r} must be non-empty and have no dots",
                                str(out))
        if not fmu.is_file():
            raise DrillsimError(f"component {comp!r}: no such FMU file", str(fmu))
    variables = {comp: _model_variables(fmu) for comp, fmu in fmus.items()}

    def lookup(comp: str, var: str, where: str) -> Any | None:
        if comp not in variables:
            if check:
                raise DrillsimError(f"{where}: unknown component {comp!r} (components: "
                                    f"{', '.join(variables)})", str(out))
            return None
        v = variables[comp].get(var)
        if v is None and check:
            raise DrillsimError(f"{where}: component {comp!r} has no variable {var!r}", str(out))
        return v

    # connectors: only the connected variables, kind and type from the model description
    connectors: dict[str, dict[str, tuple[str, str]]] = {c: {} for c in fmus}
    driven: dict[tuple[str, str], Connection] = {}
    for c in conns:
        src = lookup(c.src_comp, c.src_var, f"connection {c}")
        dst = lookup(c.dst_comp, c.dst_var, f"connection {c}")
        if check:
            if src.causality != "output":
                raise DrillsimError(f"connection {c}: {c.src_comp}.{c.src_var} is "
                                    f"{src.causality}, not an output", str(out))
            if dst.causality != "input":
                raise DrillsimError(f"connection {c}: {c.dst_comp}.{c.dst_var} is "
                                    f"{dst.causality}, not an input", str(out))
            if src.type == "String" or dst.type == "String":
                raise DrillsimError(f"connection {c}: String variables cannot be connectors "
                                    "(fmpy's SSP runner supports none); make it a parameter",
                                    str(out))
            key = (c.dst_comp, c.dst_var)
            if key in driven:
                raise DrillsimError(f"connection {c}: {c.dst_comp}.{c.dst_var} is already "
                                    f"driven by {driven[key]}", str(out))
            driven[key] = c
        for comp, var, v, kind in ((c.src_comp, c.src_var, src, "output"),
                                   (c.dst_comp, c.dst_var, dst, "input")):
            if comp in connectors:
                connectors[comp][var] = (v.causality if v is not None else kind,
                                         v.type if v is not None else "Real")

    typed: dict[str, dict[str, tuple[str, Value]]] = {c: {} for c in fmus}
    skipped: list[str] = []
    for qualified, value in params.items():
        comp, var = split_name(qualified, "parameter")
        if check and comp in variables and var not in variables[comp]:
            skipped.append(qualified)  # e.g. a replacement FMU without this parameter
            continue
        v = lookup(comp, var, f"parameter {qualified}")
        if v is not None and check and v.causality not in ("parameter", "input") and not (
                v.causality == "local" and v.initial in ("exact", "approx")):
            raise DrillsimError(f"parameter {qualified}: {comp}.{var} is {v.causality}; only "
                                "parameters and inputs take values", str(out))
        kind = v.type if v is not None else _value_type(value)
        if kind == "Enumeration":
            kind = "Integer"
        if check:
            try:
                parse_value(_format_value(value, kind), kind)
            except (TypeError, ValueError):
                raise DrillsimError(f"parameter {qualified} = {value!r} is not a {kind}",
                                    str(out)) from None
        if comp in typed:
            typed[comp][var] = (kind, value)
        elif not check:
            typed.setdefault(comp, {})[var] = (kind, value)
    if skipped:  # as drillsim cosim --replace does
        warnings.warn(f"{out}: the FMU(s) lack the parameter(s) {', '.join(skipped)}; not "
                      "written (they keep their own defaults)", stacklevel=2)

    # FMU files inside the zip: resources/<file name>, one copy per distinct file; a component
    # with String parameters gets its own copy carrying them as its defaults (fmpy cannot set
    # String parameters, so they are not in the parameter set)
    string_defaults = {comp: {var: value for var, (kind, value) in vals.items()
                              if kind == "String"} for comp, vals in typed.items()}
    sources: dict[str, str] = {}
    by_file: dict[Path, str] = {}
    own_copy: dict[str, tuple[Path, str]] = {}
    used: set[str] = set()
    for comp, fmu in fmus.items():
        real = fmu.resolve()
        if string_defaults.get(comp):
            arc = f"resources/{comp}_{fmu.name}"
            used.add(arc)
            own_copy[comp] = (real, arc)
            sources[comp] = arc
            continue
        if real in by_file:
            sources[comp] = by_file[real]
            continue
        arc = f"resources/{fmu.name}"
        if arc in used:
            arc = f"resources/{comp}_{fmu.name}"
        used.add(arc)
        by_file[real] = arc
        sources[comp] = arc
    extra = dict(resources or {})
    for fname in extra:
        if f"resources/{fname}" in used or fname == Path(PARAMETER_SET).name:
            raise DrillsimError(f"resource {fname!r} clashes with an FMU or the parameter set",
                                str(out))

    sys_name = name or out.stem
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": sys_name, "generationTool": _tool()})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": sys_name})
    if description:
        system.set("description", description)
    ssv_values = {f"{comp}.{var}": kv for comp, vals in typed.items()
                  for var, kv in vals.items() if kv[0] != "String"}
    if ssv_values:  # the system's one parameter set (SSP 1.0: before Elements)
        ET.SubElement(ET.SubElement(system, _q("ssd", "ParameterBindings")),
                      _q("ssd", "ParameterBinding"),
                      {"source": PARAMETER_SET, "type": SSV_MIME})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    for comp in fmus:
        el = ET.SubElement(elements, _q("ssd", "Component"),
                           {"name": comp, "source": sources[comp], "type": FMU_MIME})
        if connectors[comp]:
            cs = ET.SubElement(el, _q("ssd", "Connectors"))
            for var, (kind, vtype) in connectors[comp].items():
                cn = ET.SubElement(cs, _q("ssd", "Connector"), {"name": var, "kind": kind})
                ET.SubElement(cn, _q("ssc", vtype if vtype in TYPES else "Real"))
        inline = {var: kv for var, kv in typed.get(comp, {}).items() if kv[0] != "String"}
        if inline:  # this component's share of the parameter set (libcosim)
            bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            values.append(_parameter_set(PARAMETER_SET_NAME, inline))
    if conns:
        cs = ET.SubElement(system, _q("ssd", "Connections"))
        for c in conns:
            ET.SubElement(cs, _q("ssd", "Connection"),
                          {"startElement": c.src_comp, "startConnector": c.src_var,
                           "endElement": c.dst_comp, "endConnector": c.dst_var})
    exp = {"startTime": repr(float(start_time))}
    if stop_time is not None:
        exp["stopTime"] = repr(float(stop_time))
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), exp)
    if step is not None:
        if not (step > 0 and math.isfinite(step)):
            raise DrillsimError(f"step must be > 0, got {step!r}", str(out))
        ann = ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")),
                            _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
        alg = ET.SubElement(ann, _q("osp", "Algorithm"))
        ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(step))})
        # OMSimulator: its fixed-step master (without it: "[NewSystem] internal error")
        oms = ET.SubElement(ET.SubElement(system, _q("ssd", "Annotations")),
                            _q("ssc", "Annotation"), {"type": OMS_ANNOTATION})
        info = ET.SubElement(ET.SubElement(oms, _q("oms", "Annotations")),
                             _q("oms", "SimulationInformation"))
        ET.SubElement(info, _q("oms", "FixedStepMaster"),
                      {"description": "oms-ma", "stepSize": repr(float(step)),
                       "absoluteTolerance": "0.0001", "relativeTolerance": "0.0001"})

    ssv = _parameter_set(PARAMETER_SET_NAME, ssv_values)

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_NAME, _xml_bytes(root))
            zf.writestr(PARAMETER_SET, _xml_bytes(ssv))
            for real, arc in by_file.items():
                zf.write(real, arc)
            for comp, (real, arc) in own_copy.items():
                zf.writestr(arc, fmu_with_defaults(real, string_defaults[comp]))
            for fname, content in extra.items():
                if isinstance(content, bytes):
                    zf.writestr(f"resources/{fname}", content)
                else:
                    zf.write(Path(content), f"resources/{fname}")

    atomic_write(out, write)
    return out


def _tool() -> str:
    from drillsim import __version__

    return f"drillsim {__version__}"


# --------------------------------------------------------------------------- reading


def _read_parameter_set(ps: ET.Element, prefix: str, source: str,
                        into: dict[str, Value], types: dict[str, str]) -> None:
    params = ps.find("ssv:Parameters", NS)
    if params is None:
        return
    for p in params.findall("ssv:Parameter", NS):
        pname = p.get("name")
        if not pname:
            raise DrillsimError("ssv:Parameter without a name", source)
        for kind in (*TYPES, "Enumeration"):
            el = p.find(f"ssv:{kind}", NS)
            if el is None:
                continue
            text = el.get("value")
            if text is None:
                raise DrillsimError(f"parameter {pname!r} has no value", source)
            try:
                value = parse_value(text, kind)
            except ValueError:
                raise DrillsimError(f"parameter {pname!r}: {text!r} is not a {kind}",
                                    source) from None
            into[prefix + pname] = value
            types[prefix + pname] = "Integer" if kind == "Enumeration" else kind
            break
        else:
            raise DrillsimError(f"parameter {pname!r}: unsupported type (Real, Integer, "
                                "Boolean, String only)", source)


def _carried_strings(zf: zipfile.ZipFile, member: str) -> dict[str, str]:
    """String parameters an FMU inside the SSP carries as defaults (:func:`fmu_with_defaults`;
    drillsim's FMUs read them at instantiation): variable → value, for the FMU's String
    parameters only. Empty for an FMU without a drillsim defaults file."""
    import io
    import json

    if member not in zf.namelist():
        return {}
    try:
        with zipfile.ZipFile(io.BytesIO(zf.read(member))) as fmu:
            names = set(fmu.namelist())
            if DEFAULTS_MEMBER not in names or "modelDescription.xml" not in names:
                return {}
            md = ET.fromstring(fmu.read("modelDescription.xml"))
            data = json.loads(fmu.read(DEFAULTS_MEMBER).decode("utf-8"))
    except (zipfile.BadZipFile, ET.ParseError, ValueError, OSError):
        return {}
    section = data.get(md.get("modelName", ""), {}) if isinstance(data, dict) else {}
    strings = {sv.get("name") for sv in md.iter("ScalarVariable")
               if sv.get("causality") == "parameter" and sv.find("String") is not None}
    return {k: v for k, v in section.items() if k in strings and isinstance(v, str)}


def read_ssp(path: str | Path) -> System:
    """Read an SSP file's system: components, connections, parameters (inline bindings and
    bindings to ``.ssv`` files in the zip, system-level ones last; then the String
    parameters the components' FMU copies carry), default experiment (start, stop, and the
    step from the Open Simulation Platform annotation). Raises DrillsimError for a file
    that is not an SSP, nested systems, or a connection to or from the system's own
    connectors."""
    p = Path(path)
    src = str(p)
    try:
        zf = zipfile.ZipFile(p)
    except FileNotFoundError:
        raise DrillsimError("no such SSP file", src) from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise DrillsimError(f"not an SSP (zip) file: {exc}", src) from None
    with zf:
        names = set(zf.namelist())
        if SSD_NAME not in names:
            raise DrillsimError(f"no {SSD_NAME} in the SSP", src)
        try:
            root = ET.fromstring(zf.read(SSD_NAME))
        except ET.ParseError as exc:
            raise DrillsimError(f"{SSD_NAME}: {exc}", src) from None

        def read_zip_xml(member: str) -> ET.Element:
            member = member.lstrip("./")
            if member not in names:
                raise DrillsimError(f"parameter binding source {member!r} is not in the SSP",
                                    src)
            try:
                return ET.fromstring(zf.read(member))
            except ET.ParseError as exc:
                raise DrillsimError(f"{member}: {exc}", src) from None

        if root.tag != _q("ssd", "SystemStructureDescription"):
            raise DrillsimError(f"{SSD_NAME}: root element is not an SSP 1.0 "
                                "ssd:SystemStructureDescription", src)
        system = root.find("ssd:System", NS)
        if system is None:
            raise DrillsimError(f"{SSD_NAME}: no ssd:System", src)
        sys_name = system.get("name") or root.get("name") or p.stem
        components: dict[str, str] = {}
        parameters: dict[str, Value] = {}
        types: dict[str, str] = {}
        elements = system.find("ssd:Elements", NS)
        for el in list(elements) if elements is not None else []:
            if el.tag == _q("ssd", "System"):
                raise DrillsimError(f"{SSD_NAME}: nested systems are not supported "
                                    f"({el.get('name')!r})", src)
            if el.tag != _q("ssd", "Component"):
                continue
            cname, source = el.get("name"), el.get("source")
            if not cname or not source:
                raise DrillsimError(f"{SSD_NAME}: a component needs a name and a source", src)
            if cname in components:
                raise DrillsimError(f"{SSD_NAME}: component {cname!r} appears twice", src)
            components[cname] = source
            for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                prefix = cname + "." + (b.get("prefix") or "")
                if b.get("source"):
                    ps = read_zip_xml(b.get("source", ""))
                    _read_parameter_set(ps, prefix, src, parameters, types)
                for ps in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                    _read_parameter_set(ps, prefix, src, parameters, types)
        # system-level bindings name component.variable
        for b in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            prefix = b.get("prefix") or ""
            if b.get("source"):
                _read_parameter_set(read_zip_xml(b.get("source", "")), prefix, src,
                                    parameters, types)
            for ps in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                _read_parameter_set(ps, prefix, src, parameters, types)
        connections: list[Connection] = []
        for c in system.findall("ssd:Connections/ssd:Connection", NS):
            a = [c.get(k) for k in ("startElement", "startConnector", "endElement",
                                    "endConnector")]
            if not a[0] or not a[2]:
                raise DrillsimError(f"{SSD_NAME}: connection {a[1]} -> {a[3]} has no "
                                    "startElement/endElement (connections to the system's "
                                    "own connectors are not supported)", src)
            if not a[1] or not a[3]:
                raise DrillsimError(f"{SSD_NAME}: a connection lacks startConnector or "
                                    "endConnector", src)
            connections.append(Connection(*a))  # type: ignore[arg-type]
        start, stop, step = 0.0, None, None
        exp = root.find("ssd:DefaultExperiment", NS)
        if exp is not None:
            try:
                start = float(exp.get("startTime", "0"))
                stop = float(exp.get("stopTime")) if exp.get("stopTime") else None
                for ann in exp.findall("ssd:Annotations/ssc:Annotation", NS):
                    if ann.get("type") != OSP_ANNOTATION:
                        continue
                    fs = ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
                    if fs is not None and fs.get("baseStepSize"):
                        step = float(fs.get("baseStepSize", ""))
            except ValueError as exc:
                raise DrillsimError(f"{SSD_NAME}: DefaultExperiment: {exc}", src) from None
        for cname, source in components.items():  # String parameters the FMU copies carry
            for var, value in _carried_strings(zf, source.lstrip("./")).items():
                key = f"{cname}.{var}"
                if key not in parameters:
                    parameters[key] = value
                    types[key] = "String"
    return System(name=sys_name, components=components, connections=connections,
                  parameters=parameters, start_time=start, stop_time=stop, step=step,
                  description=system.get("description") or "", path=p,
                  parameter_types=types)


# --------------------------------------------------------------------------- standard systems

#: FMU file of each standard component in the folder ``build_fmu.py`` writes.
FMU_FILES = {name: f"{name}.fmu" for name in
             ("DrillString", "HoistPI", "TopDrivePI", "ToolFaceController", "Schedule",
              "TorqueRocking")}

#: Rig loops: Schedule → HoistPI/TopDrivePI → DrillString, the plant feeding back (the
#: top-drive speed set point comes from the Schedule or the ToolFaceController).
RIG_CONNECTIONS = (
    ("Schedule", "block_velocity_setpoint", "HoistPI", "block_velocity_setpoint"),
    ("DrillString", "block_velocity", "HoistPI", "block_velocity"),
    ("HoistPI", "hook_load", "DrillString", "hook_load"),
    ("DrillString", "wob", "HoistPI", "wob"),
    ("DrillString", "motor_differential_pressure", "HoistPI", "motor_differential_pressure"),
    ("DrillString", "top_drive_speed", "TopDrivePI", "top_drive_speed"),
    ("TopDrivePI", "top_drive_torque", "DrillString", "top_drive_torque"),
    ("Schedule", "pump_flow", "DrillString", "pump_flow"),
)
#: Rotary drilling: the schedule sets the top-drive speed.
ROTARY_CONNECTIONS = (
    *RIG_CONNECTIONS,
    ("Schedule", "top_drive_speed_setpoint", "TopDrivePI", "top_drive_speed_setpoint"),
)
#: Tool-face loop: set point (and its on/off Boolean) and MWD tool face →
#: ToolFaceController → TopDrivePI.
#: The motor ΔP to the tool-face controller (its reactive-torque feedforward).
REACTIVE_CONNECTION = ("DrillString", "motor_differential_pressure", "ToolFaceController",
                       "motor_differential_pressure")
TOOL_FACE_CONNECTIONS = (
    ("Schedule", "tool_face_setpoint", "ToolFaceController", "tool_face_setpoint"),
    ("Schedule", "tool_face_active", "ToolFaceController", "tool_face_active"),
    ("DrillString", "tool_face_mwd", "ToolFaceController", "tool_face_mwd"),
    ("DrillString", "top_drive_angle", "ToolFaceController", "top_drive_angle"),
    REACTIVE_CONNECTION,
    ("ToolFaceController", "top_drive_speed_setpoint", "TopDrivePI", "top_drive_speed_setpoint"),
)
#: The slide: the bundled case ``slide_lateral`` (sliding on bottom at 60 ft/h with the motor,
#: tool face to 90 deg from 60 s); its schedule, gains and tool-face timing come from the case.
SLIDE_CASE = "slide_lateral"
SLIDE_END_S = 900.0
#: Torque rocking (drillsim.control.rocking): the TorqueRocking block between the ToolFaceController
#: and the TopDrivePI; the controller sees the centre angle, not the swinging top drive.
ROCKING_CONNECTIONS = (
    ("Schedule", "tool_face_setpoint", "ToolFaceController", "tool_face_setpoint"),
    ("Schedule", "tool_face_active", "ToolFaceController", "tool_face_active"),
    ("DrillString", "tool_face_mwd", "ToolFaceController", "tool_face_mwd"),
    REACTIVE_CONNECTION,
    ("TorqueRocking", "centre_angle", "ToolFaceController", "top_drive_angle"),
    ("ToolFaceController", "top_drive_speed_setpoint", "TorqueRocking",
     "top_drive_speed_setpoint_in"),
    ("DrillString", "top_drive_angle", "TorqueRocking", "top_drive_angle"),
    ("TorqueRocking", "top_drive_speed_setpoint", "TopDrivePI", "top_drive_speed_setpoint"),
)
#: The lateral (drillsim.autotune.lateral) through the FMUs: its first stand on the bundled case
#: ``drill_lateral_autotune`` (the plant has one string length: no connection is made), with
#: the FrictionEstimator learning from the plant's ports, the ToolFaceTuner turning the estimate
#: into (K, T_d, τ) and the ToolFaceController redesigning itself from them.
LATERAL_CASE = "drill_lateral_autotune"
#: The estimator's case: the well's planning case (same well, shoe and string), whose friction
#: factors (0.1 cased, 0.3 open hole) are the prior, as ``autotune.prior_friction_*``.
LATERAL_PRIOR_CASE = "appalachia"
LATERAL_SLIDE_S = 600.0
LATERAL_FMUS = ("FrictionEstimator", "ToolFaceTuner")
LATERAL_CONNECTIONS = (
    *[("DrillString", v, "FrictionEstimator", v) for v in
      ("hook_load_measured", "surface_torque", "block_velocity", "top_drive_speed", "bit_depth",
       "hole_depth")],
    ("Schedule", "pump_flow", "FrictionEstimator", "pump_flow"),
    ("DrillString", "bit_depth", "ToolFaceTuner", "bit_depth"),
    ("DrillString", "hole_depth", "ToolFaceTuner", "hole_depth"),
    ("Schedule", "block_velocity_setpoint", "ToolFaceTuner", "rop_setpoint"),
    ("Schedule", "tool_face_active", "ToolFaceTuner", "sliding"),
    *[("FrictionEstimator", v, "ToolFaceTuner", v) for v in
      ("mu_open", "mu_cased", "mu_open_sd", "mu_cased_sd")],
    ("ToolFaceTuner", "plant_gain", "ToolFaceController", "plant_gain_in"),
    ("ToolFaceTuner", "dead_time", "ToolFaceController", "dead_time_in"),
    ("ToolFaceTuner", "time_constant", "ToolFaceController", "time_constant_in"),
)
#: Swing of slide_rocking [rev each way]: on the 5,000 ft lateral a full turn each way
#: already reaches the bit while sliding and swings the tool face, and with the draw-works
#: on ROP ½ turn puts enough weight through to stall the motor (docs/rocking.md).
SLIDE_ROCKING_TURNS = 0.25


def rig_parameters(case_name: str) -> dict[str, Value]:
    """Case and PI parameters for a bundled case (or case path): the DrillString's ``case``
    and the gains :func:`drillsim.control.tuning.tune_rig` computes for its model and static hook
    load (the hoist's bias)."""
    from drillsim.case import load_case
    from drillsim.control.tuning import tune_rig
    from drillsim.physics.model import build_model
    from drillsim.physics.simulator import Simulation

    model = build_model(load_case(case_name))
    sim = Simulation(model)
    tn = tune_rig(model, sim.static_hook_load_n)
    return {
        "DrillString.case": case_name,
        "HoistPI.kp": tn.hoist_kp,
        "HoistPI.ti": tn.hoist_ti_s,
        "HoistPI.hook_load_bias": tn.hook_load_bias_n,
        "HoistPI.max_hook_load": tn.max_hook_load_n,
        **{f"HoistPI.{k}": v for k, v in hoist_limit_parameters(model).items()},
        "TopDrivePI.kp": tn.top_drive_kp,
        "TopDrivePI.ti": tn.top_drive_ti_s,
        "TopDrivePI.torque_limit": tn.torque_limit_nm,
    }


def hoist_limit_parameters(model: Any) -> dict[str, Value]:
    """HoistPI.fmu's autodriller limits (0: off) and their gains for a Model's case
    (:func:`drillsim.control.tuning.tune_limits`)."""
    from drillsim.control.tuning import tune_limits

    lim = tune_limits(model)
    return {"max_wob": lim.max_wob_n if math.isfinite(lim.max_wob_n) else 0.0,
            "max_motor_differential_pressure": (lim.max_differential_pa
                                                if math.isfinite(lim.max_differential_pa)
                                                else 0.0),
            "limit_kp": lim.kp_m_s_per_n, "limit_ti": lim.ti_s,
            "wob_per_pressure": lim.wob_per_pa}


def tool_face_parameters(case: Any, model: Any = None) -> dict[str, Value]:
    """ToolFaceController.fmu's parameters from a Case's ``[mwd]`` and ``[controllers]``:
    MWD timing, plant gain, phase margin, law, shaped orienting move and the reactive-torque
    feedforward's gain for the case's string (``model``: the case's Model, when the caller
    has it; T_d, τ and the hand overrides are each caller's)."""
    from drillsim.control.tuning import reactive_gain_deg_per_pa
    from drillsim.physics.model import build_model

    mwd, ctl = case.values["mwd"], case.values["controllers"]
    reactive = (reactive_gain_deg_per_pa(model if model is not None else build_model(case))
                if ctl["tool_face_reactive_feedforward"] else 0.0)
    return {"mwd_latency": mwd["latency_s"], "mwd_update_period": mwd["update_period_s"],
            "reactive_gain": reactive,
            "plant_gain": ctl["tool_face_plant_gain"],
            "phase_margin": ctl["tool_face_phase_margin_deg"],
            "predictor": ctl["tool_face_law"] == "predictor",
            "orient_overdrive": ctl["tool_face_orient_overdrive"],
            "orient_threshold": ctl["tool_face_orient_threshold_deg"]}


def tool_face_timing(case_name: str) -> tuple[float, float]:
    """Dead time and time constant [s] for the tool-face controller of a case: the case's
    ``controllers.tool_face_dead_time_s``/``tool_face_time_constant_s`` when given, else
    the values the project's step test measures (:func:`drillsim.analysis.step_test.step_test`,
    positional top-drive move, the thesis's method)."""
    from drillsim.case import load_case

    case = load_case(case_name)
    ctl = case.values["controllers"]
    td, tau = ctl["tool_face_dead_time_s"], ctl["tool_face_time_constant_s"]
    if td is None or tau is None:
        from drillsim.analysis.step_test import step_test

        result = step_test(case, method="position", fit=False)
        td = result.dead_time_s if td is None else td
        tau = result.time_constant_s if tau is None else tau
    return float(td), float(tau)


def standard_systems(fmu_dir: str | Path, out_dir: str | Path, step: float = 0.01
                     ) -> list[Path]:
    """Write the standard closed loops as SSP files into ``out_dir`` from the FMUs in
    ``fmu_dir`` (``build_fmu.py``'s output); returns their paths:

    - ``rotary_step.ssp``: Schedule → TopDrivePI/HoistPI → DrillString on the bundled case
      ``string1_step`` (string #1 off bottom, top drive 0 → 60 rpm at 10 s), 40 s;
    - ``drill_ahead.ssp``: the same loops on ``operating_parameters`` (the thesis 60 s
      operating-parameter schedule, Table 4.5), 60 s;
    - ``slide_toolface.ssp``: adds the ToolFaceController between the MWD tool face and
      the TopDrivePI on ``well_lateral`` (string #1 off bottom in the lateral well) with the
      schedule ``resources/slide_toolface_schedule.csv`` carried in the SSP (tool face
      90° at 5 s, 270° at 150 s; no rotation, no flow), 300 s.

    The Schedule's ``table`` is the bundled case name where the case's own schedule is the
    one to run (every master finds it), else a file in the SSP (``drillsim cosim`` hands
    the FMU the extracted path; other masters need the working directory at the extracted
    SSP, as :func:`drillsim.fmi.cosim.run_fmpy` arranges). Gains: :func:`rig_parameters`;
    tool-face dead time and time constant: :func:`tool_face_timing`. A native
    ``DrillString.fmu`` (case baked at export) is exported again for each system's case.

    - ``slide_rocking.ssp``: ``slide_toolface`` with the TorqueRocking block between the
      ToolFaceController and the TopDrivePI (``SLIDE_ROCKING_TURNS`` each way at the
      case's ``[rocking]`` speed; the controller reads ``TorqueRocking.centre_angle``).
    - ``drill_lateral_autotune.ssp`` (when ``fmu_dir`` has the FrictionEstimator and
      ToolFaceTuner FMUs): the first stand of ``LATERAL_CASE`` without rotation (schedule
      ``resources/drill_lateral_autotune_stand.csv``,
      :func:`drillsim.autotune.lateral.fmu_stand_schedule`), ``LATERAL_CONNECTIONS``.
    """
    fmus = Path(fmu_dir)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    missing = [f for f in FMU_FILES.values() if not (fmus / f).is_file()]
    if missing:
        raise DrillsimError(f"missing FMU(s) {', '.join(missing)} (build them with "
                            "python build_fmu.py or drillsim build-fmu)", str(fmus))
    with TemporaryDirectory(prefix="drillsim_plants_") as tmp:
        plants = _Plants(fmus / FMU_FILES["DrillString"], Path(tmp))
        return _write_standard_systems(fmus, out, step, plants)


class _Plants:
    """The DrillString FMU for a case: the build's pythonfmu plant takes the case as its
    String parameter ``case``; a native plant (no ``case`` parameter, the case is baked at
    export) is exported once per case (:func:`drillsim.fmi.native_fmu.export_fmu`, for the
    platforms the given plant carries)."""

    def __init__(self, fmu: Path, tmp: Path) -> None:
        self.fmu, self.tmp = fmu, tmp
        self.native = "case" not in _model_variables(fmu)
        self._exported: dict[str, Path] = {}

    def fmu_for(self, case_name: str) -> Path:
        if not self.native:
            return self.fmu
        if case_name not in self._exported:
            from drillsim.fmi.native_fmu import PLATFORMS, export_fmu

            with zipfile.ZipFile(self.fmu) as zf:
                platforms = sorted({n.split("/")[1] for n in zf.namelist()
                                    if n.startswith("binaries/") and n.count("/") >= 2}
                                   & set(PLATFORMS))
            self._exported[case_name] = export_fmu(
                case_name, self.tmp / f"DrillString_{case_name}.fmu",
                platforms=platforms or ["linux64"])
        return self._exported[case_name]

    def parameters(self, case_name: str) -> dict[str, Value]:
        """:func:`rig_parameters` without ``DrillString.case`` for a native plant."""
        params = rig_parameters(case_name)
        if self.native:
            params.pop("DrillString.case")
        return params


def _write_standard_systems(fmus: Path, out: Path, step: float, plants: _Plants
                            ) -> list[Path]:
    from drillsim.case import load_case
    from drillsim.units import RPM

    blocks = {n: fmus / FMU_FILES[n] for n in ("Schedule", "HoistPI", "TopDrivePI")}
    written = []
    for name, case_name, what in (
            ("rotary_step", "string1_step", "top drive 0 -> 60 rpm off bottom, string #1"),
            ("drill_ahead", "operating_parameters",
             "thesis operating-parameter schedule (Table 4.5), string #1")):
        end = load_case(case_name).value("solver", "end_time_s")
        params = {**plants.parameters(case_name), "Schedule.table": case_name}
        rig = {**blocks, "DrillString": plants.fmu_for(case_name)}
        written.append(write_ssp(out / f"{name}.ssp", rig, ROTARY_CONNECTIONS, params,
                                 stop_time=end, step=step, name=name,
                                 description=f"{what}; case {case_name}"))

    case_name = SLIDE_CASE
    case = load_case(case_name)
    rig = {**blocks, "DrillString": plants.fmu_for(case_name)}
    dead_time, time_constant = tool_face_timing(case_name)
    params = {
        **plants.parameters(case_name),
        "Schedule.table": case_name,
        "ToolFaceController.dead_time": dead_time,
        "ToolFaceController.time_constant": time_constant,
        **{f"ToolFaceController.{k}": v for k, v in tool_face_parameters(case).items()},
        # no tuner in these systems: the retune inputs are held at 0 ("keep the design")
        **{f"ToolFaceController.{k}": 0.0
           for k in ("plant_gain_in", "dead_time_in", "time_constant_in")},
        "DrillString.mwd_update_period": case.values["mwd"]["update_period_s"],
        "DrillString.mwd_latency": case.values["mwd"]["latency_s"],
    }
    written.append(write_ssp(
        out / "slide_toolface.ssp",
        {**rig, "ToolFaceController": fmus / FMU_FILES["ToolFaceController"]},
        [*RIG_CONNECTIONS, *TOOL_FACE_CONNECTIONS], params,
        stop_time=SLIDE_END_S, step=step, name="slide_toolface",
        description=f"slide on bottom, tool face oriented to 90 deg and held, case {case_name}"))
    rocking = case.values["rocking"]
    written.append(write_ssp(
        out / "slide_rocking.ssp",
        {**rig, "ToolFaceController": fmus / FMU_FILES["ToolFaceController"],
         "TorqueRocking": fmus / FMU_FILES["TorqueRocking"]},
        [*RIG_CONNECTIONS, *ROCKING_CONNECTIONS],
        {**params, "TorqueRocking.enabled": True,
         "TorqueRocking.turns_cw": SLIDE_ROCKING_TURNS,
         "TorqueRocking.turns_ccw": SLIDE_ROCKING_TURNS,
         "TorqueRocking.speed": rocking["speed_rpm"] * RPM,
         "TorqueRocking.acceleration": rocking["acceleration_rpm_per_s"] * RPM,
         "TorqueRocking.position_gain": rocking["position_gain_per_s"]},
        stop_time=SLIDE_END_S, step=step, name="slide_rocking",
        description=f"slide_toolface with torque rocking {SLIDE_ROCKING_TURNS:g} turn each "
                    f"way between the tool-face controller and the top drive, case {case_name}"))
    if all((fmus / f"{n}.fmu").is_file() for n in LATERAL_FMUS):
        written.append(_lateral_system(fmus, out, step, plants))
    return written


def _lateral_system(fmus: Path, out: Path, step: float, plants: _Plants) -> Path:
    """``drill_lateral_autotune.ssp`` (``LATERAL_CASE``'s first stand through the FMUs)."""
    from drillsim.autotune.lateral import LateralPlan, fmu_stand_schedule
    from drillsim.autotune.tuner import ToolFaceTuner, TunerSettings
    from drillsim.case import load_case
    from drillsim.control.schedule import Schedule
    from drillsim.control.tuning import bit_damper_n_s_per_m
    from drillsim.physics.model import build_model
    from drillsim.units import FT, GPM

    case = load_case(LATERAL_CASE)
    plan = LateralPlan.from_case(case)
    rows, times = fmu_stand_schedule(plan, plan.tool_face_targets_deg[0], LATERAL_SLIDE_S)
    with TemporaryDirectory(prefix="drillsim_lateral_") as tmp:
        table = Path(tmp) / "drill_lateral_autotune_stand.csv"
        Schedule(["time_s", "rop_ft_per_h", "top_drive_rpm", "flow_gpm", "tool_face_deg"],
                 rows).to_csv(table)
        mwd = case.values["mwd"]
        settings = TunerSettings(prior_mu_open=plan.prior_friction_open_hole,
                                 default_rop_m_s=plan.slide_rop_ft_per_h * FT / 3600.0)
        first, _ = ToolFaceTuner("appalachia_slide", settings).lookup(
            plan.start_hole_depth_ft, plan.slide_rop_ft_per_h, plan.prior_friction_open_hole)
        model = build_model(case)
        params = {
            **plants.parameters(LATERAL_CASE),
            "HoistPI.kp": bit_damper_n_s_per_m(model, plan.flow_gpm * GPM), "HoistPI.ti": 1.0,
            "Schedule.table": f"resources/{table.name}",
            **{f"ToolFaceController.{k}": v
               for k, v in tool_face_parameters(case, model).items()},
            "ToolFaceController.plant_gain": first["plant_gain"],  # the map's, not the case's
            "ToolFaceController.dead_time": first["dead_time_s"],
            "ToolFaceController.time_constant": first["time_constant_s"],
            "DrillString.mwd_update_period": mwd["update_period_s"],
            "DrillString.mwd_latency": mwd["latency_s"],
            "FrictionEstimator.case": LATERAL_PRIOR_CASE,
            "FrictionEstimator.sensors": "top_element",
            "ToolFaceTuner.case": LATERAL_PRIOR_CASE,
            "ToolFaceTuner.prior_mu_open": plan.prior_friction_open_hole,
            "ToolFaceTuner.default_rop": plan.slide_rop_ft_per_h * FT / 3600.0,
        }
        comps = {n: fmus / f"{n}.fmu" for n in ("Schedule", "HoistPI", "TopDrivePI",
                                                 "ToolFaceController", *LATERAL_FMUS)}
        return write_ssp(
            out / "drill_lateral_autotune.ssp",
            {**comps, "DrillString": plants.fmu_for(LATERAL_CASE)},
            [*RIG_CONNECTIONS, *TOOL_FACE_CONNECTIONS, *LATERAL_CONNECTIONS], params,
            stop_time=times.setpoint_s + LATERAL_SLIDE_S, step=step,
            resources={table.name: table.read_bytes()}, name="drill_lateral_autotune",
            description=f"the first stand of {LATERAL_CASE} (pick-up, slack-off, slide "
                        f"{LATERAL_SLIDE_S:g} s to {plan.tool_face_targets_deg[0]:g} deg) with "
                        "the friction estimator and the tuner retuning the tool-face "
                        "controller")


if __name__ == "__main__":  # python -m drillsim.fmi.ssp [FMU_DIR [OUT_DIR]]
    import sys

    args = sys.argv[1:]
    try:
        for written in standard_systems(args[0] if args else "build/fmu",
                                        args[1] if len(args) > 1 else "build/ssp"):
            print(f"wrote {written}")
    except DrillsimError as exc:
        print(f"drillsim.fmi.ssp: error: {exc}", file=sys.stderr)
        sys.exit(2)
