"""Step latency of the generated C against CasADi's generated code and a dense C loop,
all compiled at -O2 into one program and run side by side on a recorded closed-loop
force sequence; plus the footprint of each generated controller."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from hcsynth import backends, design, load_spec, lower, simulate
from hcsynth.backends.cfamily import c_expr
from hcsynth.backends.toolchain import STRICT_C
from hcsynth.lower.program import Term
from hcsynth.lower.numeric import numeric

ROOT = Path(__file__).resolve().parents[1]
START_STEPS = 500  # the first samples: the time-varying gain is still converging there
CONFIGS = [(ex, prec, gain) for ex in ("paper-hc-p5", "paper-kb-p5") for gain in ("steady_state", "time_varying")
           for prec in ("double", "float")]


def config_design(example: str, precision: str, gain: str):
    spec = load_spec(ROOT / "examples" / f"{example}.yaml")
    tag = f"b_{example.split('-')[1]}_{'ss' if gain == 'steady_state' else 'tv'}_{precision[0]}"
    spec = spec.replace(name=tag, observer={"gain": gain}, precision=precision)
    return design(spec)


# ---------------------------------------------------------------------------------
# the two baselines, built from the same Design matrices


def casadi_step(d, precision: str, folder: Path) -> str:
    """CasADi's own generated C for the identical step (predict, correct, control)."""
    m = d.order + 1
    tv = d.time_varying
    xa = ca.SX.sym("xa", m)
    u = ca.SX.sym("u")
    y = ca.SX.sym("y")
    r = ca.SX.sym("r")
    Phi_a, Gamma_a, C_a = (ca.sparsify(ca.DM(a)) for a in (d.Phi_a, d.Gamma_a, d.C_a))
    L_aug = ca.sparsify(ca.DM(d.L_aug))
    xp = ca.mtimes(Phi_a, xa) + Gamma_a * u
    inputs, outputs = [xa, u, y, r], []
    if tv:
        Pv = ca.SX.sym("P", m * (m + 1) // 2)
        idx = {(i, j): k for k, (i, j) in enumerate((i, j) for i in range(m) for j in range(i, m))}
        P = ca.SX(m, m)
        for (i, j), k in idx.items():
            P[i, j] = Pv[k]
            P[j, i] = Pv[k]
        P1 = ca.mtimes([Phi_a, P, Phi_a.T]) + ca.sparsify(ca.DM(d.Q))
        K = P1[:, 0] / (P1[0, 0] + d.R)
        Pn = P1 - ca.mtimes(K, P1[0, :])
        inputs.append(Pv)
        Pn_v = ca.vertcat(*[Pn[i, j] for (i, j) in idx])
    else:
        K = ca.sparsify(ca.DM(d.kalman_gain))
    xn = xp + K * (y - ca.mtimes(C_a, xp))
    un = d.Lr * r - ca.mtimes(L_aug, xn)
    outputs = [xn, un] + ([Pn_v] if tv else [])
    name = f"{d.spec.name}_casadi"
    f = ca.Function(name, inputs, outputs)
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": True, "casadi_real": precision, "casadi_int": "long long int"})
    cg.add(f)
    cg.generate(str(folder) + "/")
    return name


def dense_step(d, precision: str, folder: Path) -> str:
    """A plain hand-written C loop over the dense matrices (what one writes without a generator)."""
    m = d.order + 1
    tv = d.time_varying
    real = precision
    lit = numeric(precision).literal
    name = f"{d.spec.name}_dense"

    def arr(a):
        return "{" + ", ".join(lit(v) for v in np.ravel(a)) + "}"

    tv_decl = f"static const {real} Q[{m}] = {arr(np.diag(d.Q))};\n" if tv else \
        f"static const {real} K[{m}] = {arr(d.kalman_gain)};\n"
    tv_code = f"""
    {real} T[{m}][{m}], P1[{m}][{m}], Kk[{m}], den;
    for (i = 0; i < {m}; ++i) for (j = 0; j < {m}; ++j) {{
        T[i][j] = 0; for (k = 0; k < {m}; ++k) T[i][j] += Phi_a[i][k] * s->P[k][j]; }}
    for (i = 0; i < {m}; ++i) for (j = 0; j < {m}; ++j) {{
        P1[i][j] = (i == j) ? Q[i] : 0; for (k = 0; k < {m}; ++k) P1[i][j] += T[i][k] * Phi_a[j][k]; }}
    den = P1[0][0] + {lit(d.R)};
    for (i = 0; i < {m}; ++i) Kk[i] = P1[i][0] / den;
    for (i = 0; i < {m}; ++i) for (j = 0; j < {m}; ++j) s->P[i][j] = P1[i][j] - Kk[i] * P1[0][j];
""" if tv else ""
    gain = "Kk" if tv else "K"
    src = f"""#include "{name}.h"
static const {real} Phi_a[{m}][{m}] = {{{", ".join(arr(row) for row in d.Phi_a)}}};
static const {real} Gamma_a[{m}] = {arr(d.Gamma_a)};
static const {real} Lbar[{m}] = {arr(d.L_aug)};
{tv_decl}
void {name}_init({name}_state *s, {real} y0)
{{
    int i, j;
    for (i = 0; i < {m}; ++i) {{ s->xa[i] = 0; for (j = 0; j < {m}; ++j) s->P[i][j] = (i == j) ? {lit(d.spec.observer.P0)} : 0; }}
    s->xa[0] = y0;
    s->u = 0;
}}
{real} {name}_step({name}_state *s, {real} y, {real} r)
{{
    {real} xp[{m}], e, u;
    int i, j, k;
    (void)k;
    for (i = 0; i < {m}; ++i) {{
        xp[i] = Gamma_a[i] * s->u;
        for (j = 0; j < {m}; ++j) xp[i] += Phi_a[i][j] * s->xa[j];
    }}{tv_code}
    e = y - xp[0];
    u = {lit(d.Lr)} * r;
    for (i = 0; i < {m}; ++i) {{ s->xa[i] = xp[i] + {gain}[i] * e; u -= Lbar[i] * s->xa[i]; }}
    s->u = u;
    return u;
}}
"""
    hdr = f"""typedef struct {{ {real} xa[{m}]; {real} P[{m}][{m}]; {real} u; }} {name}_state;
void {name}_init({name}_state *s, {real} y0);
{real} {name}_step({name}_state *s, {real} y, {real} r);
"""
    (folder / f"{name}.c").write_text(src)
    (folder / f"{name}.h").write_text(hdr)
    return name


def direct_step(d, precision: str, folder: Path) -> str | None:
    """The same steady-state step as one affine map in direct form, no delta form, no check, no
    saturation: xa' = A xa + b_u u + b_y y, u' = Lr r - (c_x xa + c_u u + c_y y) with A = (I - K C_a)
    Phi_a, b_u = (I - K C_a) Gamma_a, b_y = K, c = [L 1] times those, every sum a balanced tree of
    products: the shortest dependency chain this map has (a product and log2 5 sums a state), to
    compare with the delta form's. None for a time-varying gain (no fixed map)."""
    if d.time_varying:
        return None
    real, lit = precision, numeric(precision).literal
    m = d.order + 1
    IK = np.eye(m) - d.kalman_gain @ d.C_a
    A, bu, by = IK @ d.Phi_a, (IK @ d.Gamma_a)[:, 0], d.kalman_gain[:, 0]
    cx, cu, cy = (d.L_aug @ A)[0], (d.L_aug @ bu).item(), (d.L_aug @ by).item()
    names = [f"s->xa[{i}]" for i in range(m)] + ["s->u", "y"]

    def affine(coefs) -> str:  # the generated step's own sum printer: a balanced tree, left half first
        return "(" + c_expr([Term(float(c), n) for c, n in zip(coefs, names) if c != 0.0], str, lit) + ")"

    name = f"{d.spec.name}_direct"
    rows = [f"    const {real} xn{i} = {affine(list(A[i]) + [bu[i], by[i]])};" for i in range(m)]
    rows.append(f"    const {real} v = ({lit(float(d.Lr))}*r) - {affine(list(cx) + [cu, cy])};")
    stores = [f"    s->xa[{i}] = xn{i};" for i in range(m)]
    src = "\n".join([f'#include "{name}.h"', f"void {name}_init({name}_state *s, {real} y0)", "{",
                     *[f"    s->xa[{i}] = {'y0' if i == 0 else lit(0.0)};" for i in range(m)], f"    s->u = {lit(0.0)};",
                     "}", f"{real} {name}_step({name}_state *s, {real} y, {real} r)", "{", *rows, *stores,
                     "    s->u = v;", "    return v;", "}", ""])
    hdr = (f"typedef struct {{ {real} xa[{m}]; {real} u; }} {name}_state;\n"
           f"void {name}_init({name}_state *s, {real} y0);\n{real} {name}_step({name}_state *s, {real} y, {real} r);\n")
    (folder / f"{name}.c").write_text(src)
    (folder / f"{name}.h").write_text(hdr)
    return name


def arithmetic_step(name: str, c_text: str, folder: Path) -> str | None:
    """The generated step's own arithmetic and nothing else: its ``const`` lines up to the command
    (the same operation order), then the state stores; no finiteness check, no saturation, no
    fault bits. What any step with this arithmetic costs in this driver: the floor under the
    generated step's time. A time-varying gain's step is taken on its path before the fixed point
    (eq. 35 every sample: its gain recomputed, P and K stored, never frozen). None for a step of
    another shape."""
    start = c_text.index(f"{name}_real {name}_step(")
    body = [ln.strip() for ln in c_text[c_text.index("{", start) + 1:c_text.index("\n}\n", start)].splitlines()]
    if "if (s->gain_frozen != 0u) {" in body:  # the path before the fixed point: that test's own "} else {"
        depth, at = 0, body.index("if (s->gain_frozen != 0u) {")
        for i in range(at, len(body)):
            if body[i] == "} else {" and depth == 1:
                body = body[i + 1:]
                break
            depth += body[i].count("{") - body[i].count("}")
        else:
            return None
    consts = []
    for line in body:
        if line.startswith(f"{name}_real u = v;"):
            break
        if line.startswith("if") or line.startswith("}"):
            return None
        if line.startswith(f"const {name}_real "):
            consts.append(line)
    else:
        return None
    stores = [ln for ln in body if re.fullmatch(r"s->(xa|P|K)\[\d+\] = \w+;", ln)]
    arith = f"{name}_arith"
    src = "\n".join([f'#include "{name}.h"', f"{name}_real {arith}({name}_state *s, {name}_real y, {name}_real r);",
                     f"{name}_real {arith}({name}_state *s, {name}_real y, {name}_real r)", "{", *consts, *stores,
                     "    s->u = v;", "    return v;", "}", ""])
    (folder / f"{arith}.c").write_text(src)
    return arith


# ---------------------------------------------------------------------------------
# the driver


def driver_source(entries, steps: int, repeats: int) -> str:
    """One C program timing every variant of every config, interleaved, on recorded inputs."""
    inc, body = ["#define _POSIX_C_SOURCE 199309L", "#include <stdio.h>", "#include <stdlib.h>",
                 "#include <time.h>"], []
    for e in entries:
        inc += [f'#include "{e["hc"]}.h"', f'#include "{e["dense"]}.h"', f'#include "{e["casadi"]}.h"']
        if e.get("arith"):
            inc.append(f'{e["real"]} {e["arith"]}({e["hc"]}_state *s, {e["real"]} y, {e["real"]} r);')
        if e.get("direct"):
            inc.append(f'#include "{e["direct"]}.h"')
    body.append("""
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec * 1e9 + t.tv_nsec; }
static int cmp(const void *a, const void *b) { double x = *(const double *)a, y = *(const double *)b; return (x > y) - (x < y); }
static double median(double *v, int n) { qsort(v, (size_t)n, sizeof *v, cmp); return v[n / 2]; }
volatile double sink;
#define ALIGNED __attribute__((aligned(64)))
static unsigned char pool[1024] ALIGNED;  /* every variant's state lives here, at the same offsets */
""")
    body.append(f"int main(int argc, char **argv)\n{{\n    static double Y[{steps}], R[{steps}];\n"
                f"    double t0, best[5][{repeats}];\n    int k, rep;\n    FILE *f;\n    (void)argc;\n")
    for idx, e in enumerate(entries):
        real, m, tv = e["real"], e["m"], e["tv"]
        np_ = m * (m + 1) // 2

        def timed(prefix: str, step: str, slot: int) -> str:
            """One variant's run: its state at this repeat's offset, every sample stepped, into best[slot]."""
            return (f"{{ {prefix}_state *s = ({prefix}_state *)(void *)(pool + off); {real} acc = 0;\n"
                    f"          {prefix}_init(s, ({real})Y[0]); t0 = now();\n"
                    f"          for (k = 0; k < {steps}; ++k) acc += {step}(s, ({real})Y[k], ({real})R[k]);\n"
                    f"          best[{slot}][rep] = (now() - t0) / {steps}; sink = acc; }}")

        # the step's arithmetic alone, and the same map in direct form (steady-state gain only)
        arith = timed(e["hc"], e["arith"], 3) if e.get("arith") else ""
        arith_median = f"median(best[3], {repeats})" if e.get("arith") else "-1.0"
        direct = timed(e["direct"], f"{e['direct']}_step", 4) if e.get("direct") else ""
        direct_median = f"median(best[4], {repeats})" if e.get("direct") else "-1.0"
        body.append(f"""    f = fopen(argv[{idx + 1}], "rb");
    if (!f || fread(Y, sizeof Y[0], {steps}, f) != {steps} || fread(R, sizeof R[0], {steps}, f) != {steps}) return 2;
    fclose(f);
    for (rep = 0; rep < {repeats}; ++rep) {{
        const int off = 8 * (rep % 8);  /* the state at each of the 8 offsets in a cache line, in turn */
        {timed(e["hc"], e["hc"] + "_step", 0)}
        {timed(e["dense"], e["dense"] + "_step", 1)}
        {{ casadi_real *xa = (casadi_real *)(void *)(pool + off), *xn = xa + 8, *P = xa + 16, *Pn = xa + 40;
          casadi_real *u = xa + 64, *un = xa + 65, *y = xa + 66, *r = xa + 67;
          static casadi_real w[4096] ALIGNED;
          static long long int iw[64]; const casadi_real *arg[5]; casadi_real *res[3]; double acc = 0; int i;
          for (i = 0; i < {m}; ++i) xa[i] = 0; xa[0] = (casadi_real)Y[0]; *u = 0;
          for (i = 0; i < {np_}; ++i) P[i] = 0;
          arg[0] = xa; arg[1] = u; arg[2] = y; arg[3] = r; arg[4] = P; res[0] = xn; res[1] = un; res[2] = Pn;
          t0 = now();
          for (k = 0; k < {steps}; ++k) {{
              *y = (casadi_real)Y[k]; *r = (casadi_real)R[k];
              {e["casadi"]}(arg, res, iw, w, 0);
              for (i = 0; i < {m}; ++i) xa[i] = xn[i];
              {"for (i = 0; i < " + str(np_) + "; ++i) P[i] = Pn[i];" if tv else ""}
              *u = *un; acc += *un;
          }}
          best[2][rep] = (now() - t0) / {steps}; sink = acc; }}
        {arith}
        {direct}
    }}
    printf("{e["hc"]} %.3f %.3f %.3f %.3f %.3f\\n", median(best[0], {repeats}), median(best[1], {repeats}), median(best[2], {repeats}), {arith_median}, {direct_median});
""")
    body.append("    return 0;\n}\n")
    return "\n".join(inc) + "\n" + "".join(body)


def size_of(obj: Path, tool: str = "size") -> dict:
    out = subprocess.run([tool, "-A", str(obj)], capture_output=True, text=True, check=True).stdout
    sec = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith("."):
            sec[parts[0]] = int(parts[1])
    pick = lambda prefix: sum(v for k, v in sec.items() if k == prefix or k.startswith(prefix + "."))  # noqa: E731
    return {"text": pick(".text"), "rodata": pick(".rodata"), "data": pick(".data"), "bss": pick(".bss")}


def stack_of(su: Path, name: str) -> int:
    """Stack bytes of NAME_step from gcc's -fstack-usage output."""
    for line in su.read_text().splitlines():
        if f":{name}_step\t" in line or line.split("\t")[0].endswith(f"{name}_step"):
            return int(line.split("\t")[1])
    return -1


def run(work: Path, steps: int = 6000, repeats: int = 16, progress=print) -> dict:
    """Build everything, run the driver, measure footprints. Returns the results dict."""
    work.mkdir(parents=True, exist_ok=True)
    cc = shutil.which("gcc") or "cc"
    entries, results = [], {}
    for example, precision, gain in CONFIGS:
        d = config_design(example, precision, gain)
        name = d.spec.name
        model = lower(d, precision)
        files = backends.render(model, "c", spec_file=f"{example}.yaml")
        for fname, text in files.items():
            (work / fname).write_text(text)
        cas = casadi_step(d, precision, work)
        den = dense_step(d, precision, work)
        arith = arithmetic_step(name, files[f"{name}.c"], work)
        direct = direct_step(d, precision, work)
        tr = simulate(d, precision="double")
        n = min(steps, len(tr.y))
        reps = int(np.ceil(steps / n))
        inputs = np.concatenate([np.tile(tr.y[:n], reps)[:steps], np.tile(tr.r[:n], reps)[:steps]])
        inputs.astype("<f8").tofile(work / f"{name}.in")
        prog = model.program
        entries.append({"hc": name, "dense": den, "casadi": cas, "arith": arith, "direct": direct, "real": precision,
                        "m": d.order + 1,
                        "tv": d.time_varying, "ops": prog.operation_count(), "config": (example, precision, gain)})
        progress(f"latency: built {name} ({example}, {precision}, {gain})")
    # every variant at -O2, and (gcc) once more with gcc's SLP vectorizer off: at -O2 it packs pairs of
    # the step's scalar operations into SSE2 vectors whose shuffles sit on its loop-carried path
    builds = [("", [])] + ([("_noslp", ["-fno-tree-slp-vectorize"])] if "gcc" in Path(cc).name else [])
    objs = {}
    for tag, extra in builds:
        objs[tag] = []
        for e in entries:
            for src in (e["hc"], e["dense"], e["casadi"]) + tuple(v for v in (e["arith"], e["direct"]) if v):
                flags = STRICT_C if src in (e["hc"], e["arith"], e["direct"]) else ["-std=c99", "-w"]
                subprocess.run([cc, *flags, "-O2", *extra, "-fstack-usage", "-c", f"{src}.c", "-o", f"{src}{tag}.o"],
                               cwd=work, check=True, capture_output=True, text=True)
                objs[tag].append(f"{src}{tag}.o")
    times = {}
    for tag, _ in builds:
        for label, count in (("", steps), ("_start", min(steps, START_STEPS))):
            exe = f"driver{label}{tag}"
            (work / f"driver{label}.c").write_text(driver_source(entries, count, repeats))
            subprocess.run([cc, "-std=c99", "-O2", "-fno-strict-aliasing", f"driver{label}.c", *objs[tag], "-o",
                            exe, "-lm"], cwd=work, check=True, capture_output=True, text=True)
            progress(f"latency: running the driver ({count} samples a run{', SLP off' if tag else ''})")
            out = subprocess.run([f"./{exe}", *[f"{e['hc']}.in" for e in entries]], cwd=work, check=True,
                                 capture_output=True, text=True).stdout
            for p in (line.split() for line in out.splitlines()):
                times[p[0] + label + tag] = tuple(map(float, p[1:]))
    arm = shutil.which("arm-none-eabi-gcc")
    for e in entries:
        hc_ns, dense_ns, cas_ns, arith_ns, direct_ns = times[e["hc"]]
        (work / "probe.c").write_text(f'#include "{e["hc"]}.h"\nunsigned char probe[sizeof({e["hc"]}_state)];\n')
        subprocess.run([cc, "-c", "probe.c", "-o", "probe.o"], cwd=work, check=True)
        nm = subprocess.run(["nm", "-S", "probe.o"], cwd=work, capture_output=True, text=True, check=True).stdout
        state = next(int(ln.split()[1], 16) for ln in nm.splitlines() if ln.endswith(" probe"))
        foot = {"host": size_of(work / f"{e['hc']}.o"), "state_bytes": state,
                "stack_bytes_step": stack_of(work / f"{e['hc']}.su", e["hc"])}
        if arm:
            flags = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-Os", "-fstack-usage"]
            subprocess.run([arm, *STRICT_C, *flags, "-c", f"{e['hc']}.c", "-o", f"{e['hc']}.m4.o"], cwd=work,
                           check=True, capture_output=True, text=True)
            foot["cortex_m4_Os"] = size_of(work / f"{e['hc']}.m4.o", "arm-none-eabi-size")
            foot["cortex_m4_stack_bytes_step"] = stack_of(work / f"{e['hc']}.m4.su", e["hc"])
        example, precision, gain = e["config"]
        start_hc, _, start_cas, start_arith, _ = times[e["hc"] + "_start"]
        if e["tv"]:  # its arithmetic recomputes the gain every sample: a floor before the fixed point only
            arith_ns = -1.0
        results[e["hc"]] = {"example": example, "precision": precision, "gain": gain,
                            "hcsynth_ns": hc_ns, "dense_loop_ns": dense_ns, "casadi_ns": cas_ns,
                            "hcsynth_ns_first_samples": start_hc, "casadi_ns_first_samples": start_cas,
                            "first_samples": min(steps, START_STEPS),
                            "ratio_hcsynth_to_casadi": hc_ns / cas_ns, "ratio_hcsynth_to_dense": hc_ns / dense_ns,
                            "arithmetic_alone_ns": arith_ns if arith_ns >= 0 else None,
                            "arithmetic_alone_ns_first_samples": start_arith if start_arith >= 0 else None,
                            "ratio_arithmetic_alone_to_casadi": arith_ns / cas_ns if arith_ns >= 0 else None,
                            "direct_form_ns": direct_ns if direct_ns >= 0 else None,
                            **({"no_slp": {"hcsynth_ns": times[e["hc"] + "_noslp"][0],
                                           "casadi_ns": times[e["hc"] + "_noslp"][2],
                                           "hcsynth_ns_first_samples": times[e["hc"] + "_start_noslp"][0],
                                           "casadi_ns_first_samples": times[e["hc"] + "_start_noslp"][2]}}
                               if e["hc"] + "_noslp" in times else {}),
                            "ratio_direct_form_to_casadi": direct_ns / cas_ns if direct_ns >= 0 else None,
                            "operations": e["ops"], "footprint": foot}
    return results


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(run(ROOT / "bench" / "build"), indent=2))
