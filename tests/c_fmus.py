"""A small FMI 2.0 co-simulation FMU written in C for the tests, not built by the project: every
FMI type as input, output and parameter, a termination request and a failure with a log
message. :func:`build_typed_fmu` compiles it with the system's C compiler (the FMI 2.0 headers
ship with fmpy) into a folder and zips it as ``typed.fmu``.

The model ("typed", one step k = 0, 1, ... per fmi2DoStep, h the step):

============ =========== ======================================================================
variable     type        meaning
============ =========== ======================================================================
gain         Real par.   y = gain x + t_{k+1}, in [0, 10], 1
offset       Integer par m = n + offset + (k + 1), in [-100, 100]
invert       Boolean par c = b xor invert
prefix       String par. label = prefix + s + "#" + (k + 1)
level0       Enum. par.  the level the step count starts from: f = ((e + level0 + k) mod 3) + 1
stop_after   Integer par after this many steps fmi2DoStep asks to terminate (fmi2Discard,
                         fmi2Terminated), 0: never
finish_step  Boolean par false: the call after the last step asks, without advancing (last
                         successful time: its start); true: the last step itself completes and
                         then asks, as the Reference FMU Stair does (last successful time: its
                         end)
x, n, b, s   inputs      Real (m, within [-1000, 1000]), Integer, Boolean, String
e            input       Enumeration Level: low 1, mid 2, high 3
y, m, c,     outputs     as above (start values until the first step), and ``steps`` = k + 1
label, f
============ =========== ======================================================================

An Integer input n < 0 makes fmi2DoStep return fmi2Error after logging
``n = <n> is negative``; an x outside [-1000, 1000] makes fmi2SetReal return fmi2Error after
logging ``x = <x> is outside [-1000, 1000]``; with the Integer parameter ``fail_get_after`` > 0,
reading an output after that many steps returns fmi2Error after logging ``outputs unavailable
after <n> steps``.

:func:`build_numeric_fmu` is the same model without the Boolean and String outputs (c, label):
every output and every input it can be connected to is a Real, an Integer or an Enumeration,
what the master's compiled step (orchestrator/_kernel.c) moves.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy

__all__ = ["build_typed_fmu", "build_numeric_fmu", "GUID"]

GUID = "{6d1a8c57-0b7e-4c1f-9a51-3f1d2e7c9b40}"

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="typed" guid="{GUID}"
    description="every FMI 2.0 type (tests)" generationTool="hand-written C"
    variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="typed" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="1"/></UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Level"><Enumeration>
      <Item name="low" value="1"/><Item name="mid" value="2"/><Item name="high" value="3"/>
    </Enumeration></SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="gain" valueReference="0" causality="parameter" variability="fixed"><Real start="2" min="0" max="10" unit="1"/></ScalarVariable>
    <ScalarVariable name="offset" valueReference="1" causality="parameter" variability="fixed"><Integer start="1" min="-100" max="100"/></ScalarVariable>
    <ScalarVariable name="invert" valueReference="2" causality="parameter" variability="fixed"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="prefix" valueReference="3" causality="parameter" variability="fixed"><String start="n="/></ScalarVariable>
    <ScalarVariable name="level0" valueReference="4" causality="parameter" variability="fixed"><Enumeration declaredType="Level" start="1"/></ScalarVariable>
    <ScalarVariable name="stop_after" valueReference="5" causality="parameter" variability="fixed"><Integer start="0" min="0"/></ScalarVariable>
    <ScalarVariable name="finish_step" valueReference="6" causality="parameter" variability="fixed"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="10" causality="input" variability="continuous"><Real start="0" unit="m" min="-1000" max="1000"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="11" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="b" valueReference="12" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="s" valueReference="13" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <ScalarVariable name="e" valueReference="14" causality="input" variability="discrete"><Enumeration declaredType="Level" start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="20" causality="output" variability="continuous" initial="exact"><Real start="0" unit="m"/></ScalarVariable>
    <ScalarVariable name="m" valueReference="21" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="22" causality="output" variability="discrete" initial="exact"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="23" causality="output" variability="discrete" initial="exact"><String start="-"/></ScalarVariable>
    <ScalarVariable name="f" valueReference="24" causality="output" variability="discrete" initial="exact"><Enumeration declaredType="Level" start="1"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="25" causality="output" variability="discrete" initial="exact"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="fail_get_after" valueReference="7" causality="parameter" variability="fixed"><Integer start="0" min="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="13" dependencies=""/><Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/><Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/><Unknown index="18" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""

SOURCE = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

typedef struct {
    fmi2CallbackFunctions cb;
    fmi2String name;
    double gain; int offset; int invert; char prefix[64]; int level0; int stop_after;
    int finish_step; int fail_get_after;
    double x; int n; int b; char s[64]; int e;
    double y; int m; int c; char label[160]; int f; int steps;
    double time; int terminated;
} M;

static void say(M *m, fmi2Status st, const char *text) {
    /* formatted here: a host calling the variadic logger through an FFI sees only this string */
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, st, "typed", text);
}

static void copy(char *dst, size_t n, fmi2String src) {
    strncpy(dst, src ? src : "", n - 1); dst[n - 1] = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String x[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    M *m;
    if (type != fmi2CoSimulation || strcmp(guid, "@GUID@") != 0) return NULL;
    m = (M *)calloc(1, sizeof(M));
    m->cb = *cb; m->name = name;
    m->gain = 2.0; m->offset = 1; m->invert = 0; copy(m->prefix, sizeof m->prefix, "n=");
    m->level0 = 1; m->stop_after = 0; m->e = 1; m->f = 1; copy(m->label, sizeof m->label, "-");
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol, fmi2Real t, fmi2Real t0, fmi2Boolean stop, fmi2Real t1) {
    ((M *)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

static int unavailable(M *m, const fmi2ValueReference vr[], size_t n) {
    char text[100]; size_t i;
    if (m->fail_get_after <= 0 || m->steps < m->fail_get_after) return 0;
    for (i = 0; i < n; i++) if (vr[i] >= 20) {
        snprintf(text, sizeof text, "outputs unavailable after %d steps", m->fail_get_after);
        say(m, fmi2Error, text);
        return 1;
    }
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    M *m = (M *)c; size_t i;
    if (unavailable(m, vr, n)) return fmi2Error;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = m->gain; break; case 10: v[i] = m->x; break; case 20: v[i] = m->y; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    M *m = (M *)c; size_t i;
    if (unavailable(m, vr, n)) return fmi2Error;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 1: v[i] = m->offset; break; case 4: v[i] = m->level0; break;
        case 5: v[i] = m->stop_after; break; case 7: v[i] = m->fail_get_after; break;
        case 11: v[i] = m->n; break;
        case 14: v[i] = m->e; break; case 21: v[i] = m->m; break; case 24: v[i] = m->f; break;
        case 25: v[i] = m->steps; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 2: v[i] = m->invert; break; case 6: v[i] = m->finish_step; break;
        case 12: v[i] = m->b; break; case 22: v[i] = m->c; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 3: v[i] = m->prefix; break; case 13: v[i] = m->s; break; case 23: v[i] = m->label; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    M *m = (M *)c; size_t i; char text[100];
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 0: m->gain = v[i]; break;
        case 10:
            if (!(v[i] >= -1000.0 && v[i] <= 1000.0)) {
                snprintf(text, sizeof text, "x = %g is outside [-1000, 1000]", v[i]);
                say(m, fmi2Error, text);
                return fmi2Error;
            }
            m->x = v[i]; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 1: m->offset = v[i]; break; case 4: m->level0 = v[i]; break;
        case 5: m->stop_after = v[i]; break; case 7: m->fail_get_after = v[i]; break;
        case 11: m->n = v[i]; break;
        case 14: m->e = v[i]; break; default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 2: m->invert = v[i] != 0; break; case 6: m->finish_step = v[i] != 0; break;
        case 12: m->b = v[i] != 0; break;
        default: return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    M *m = (M *)c; size_t i;
    for (i = 0; i < n; i++) switch (vr[i]) {
        case 3: copy(m->prefix, sizeof m->prefix, v[i]); break;
        case 13: copy(m->s, sizeof m->s, v[i]); break; default: return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior) {
    M *m = (M *)c; char text[200];
    if (m->stop_after > 0 && m->steps >= m->stop_after) {
        snprintf(text, sizeof text, "stop_after = %d steps reached at t = %g s", m->stop_after, t);
        say(m, fmi2OK, text);
        m->terminated = 1;
        return fmi2Discard;
    }
    if (m->n < 0) {
        snprintf(text, sizeof text, "n = %d is negative", m->n);
        say(m, fmi2Error, text);
        return fmi2Error;
    }
    m->steps += 1; m->time = t + h;
    m->y = m->gain * m->x + m->time;
    m->m = m->n + m->offset + m->steps;
    m->c = (m->b != 0) != (m->invert != 0);
    snprintf(m->label, sizeof m->label, "%s%s#%d", m->prefix, m->s, m->steps);
    m->f = ((m->e + m->level0 + m->steps - 1) % 3) + 1;
    if (m->finish_step && m->stop_after > 0 && m->steps >= m->stop_after) {
        snprintf(text, sizeof text, "stop_after = %d steps reached at t = %g s", m->stop_after,
                 m->time);
        say(m, fmi2OK, text);
        m->terminated = 1;
        return fmi2Discard;
    }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((M *)c)->time; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return fmi2Discard;
    *v = ((M *)c)->terminated; return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }

/* not supported: FMU state, directional derivatives, input derivatives */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer o[], const fmi2Real v[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer o[], fmi2Real v[]) { return fmi2Error; }
"""


def build_typed_fmu(folder: Path) -> Path:
    """Compile the model into ``folder`` and return ``folder / "typed.fmu"``."""
    return _build(Path(folder), "typed", MODEL_DESCRIPTION)


def build_numeric_fmu(folder: Path) -> Path:
    """The model without its Boolean and String outputs, as ``folder / "numeric.fmu"``."""
    md = "".join(line + "\n" for line in MODEL_DESCRIPTION.splitlines()
                 if 'name="c"' not in line and 'name="label"' not in line)
    start, end = md.index("    <Outputs>"), md.index("    </Outputs>")
    outputs = "".join(f'<Unknown index="{i}" dependencies=""/>' for i in (13, 14, 15, 16))
    md = md[:start] + f"    <Outputs>{outputs}\n" + md[end:]
    return _build(Path(folder), "numeric", md)


def _build(folder: Path, name: str, model_description: str) -> Path:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise RuntimeError("no C compiler (gcc or cc) on PATH: the C FMU test needs one")
    build = folder / f"{name}_build"
    (build / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    (build / "sources").mkdir(exist_ok=True)
    source = build / "sources" / "typed.c"
    source.write_text(SOURCE.replace("@GUID@", GUID))
    (build / "modelDescription.xml").write_text(model_description)
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([cc, "-shared", "-fPIC", "-O1", "-Wall", "-Wno-unused-parameter", "-Wno-format-security",
                    "-I", str(headers), str(source), "-o",
                    str(build / "binaries" / "linux64" / "typed.so")],
                   check=True, capture_output=True, text=True)
    fmu = folder / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(build.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(build).as_posix())
    return fmu
